# Impulse disturbance (thesis §2.7.1, Fig. 2.3): trot at 0.3 m/s, a 0.05 s push along body y at t = 3.6 s,
# base MPC (no_wheels: true) against the wheel-assisted MPC, from 300 N in 50 N steps to 700 N.
# quadcal sweep commands/run_mpc_impulse_sweep.yaml --workers 2     (9 forces x 2 controllers = 18 runs)
command: run-mpc
description: impulse sweep, base vs wheel-assisted convex MPC
profile: a1_rw
backend: mujoco
params:
  gait: trot
  speed: 0.3
  duration: 6.0
  push_axis: y
  push_at_s: 3.6
  push_duration_s: 0.05
sweep:
  grid:
    no_wheels: [false, true]
    push_n: [300, 350, 400, 450, 500, 550, 600, 650, 700]
  metrics:
    - fell
    - peak_roll_error_rad
    - peak_pitch_error_rad
    - recovery_time_s
    - wheel_speed_max_rpm
