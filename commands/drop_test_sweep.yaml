# Drop-test sweep: wheels on and off, over drop heights, with Monte Carlo attitude offsets.
# quadcal sweep commands/drop_test_sweep.yaml --workers 2   (2 x 2 grid points x 4 seeds = 16 runs)
command: drop-test
description: wheels vs baseline over heights, random pitch/roll offsets drawn from the seed
profile: a1_rw
backend: mujoco
params:
  height: 0.3
sweep:
  grid:
    no_wheels: [false, true]
    height: [0.2, 0.3]
  seeds: 4
  random:
    pitch: [0.3, 0.6]
    roll: [-0.1, 0.1]
  metrics:
    - touchdown_attitude_error_rad.norm
    - fraction_of_limit.pitch
    - wheel_speed_max_rpm
    - fall_time_s
