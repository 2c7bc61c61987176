"""System identification as pure functions on sampled signals (no robot, no MuJoCo): Allan deviation and the IMU
noise terms it shows, white-noise statistics of sensor readings, friction and motor-strength fits from
torque–velocity samples and momentum balances, delays, first-order lags and spin-downs. Every estimate comes
with a 95 % interval. The identify-sensors and identify-actuators experiments (quadcal.experiments.identify_*)
feed them.
"""
