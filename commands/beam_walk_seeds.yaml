# Beam walk, wheels on vs off, with and without a 10 mm lateral CoM error in the controller's model, 10 seeds
# each with light random lateral pushes (15 N for 0.1 s every 1-2 s).
# quadcal sweep commands/beam_walk_seeds.yaml --workers 2   (4 grid points x 10 seeds = 40 runs)
command: beam-walk
description: wheel-assisted narrow trot vs the base MPC on a 6 cm x 3 m beam at 0.2 m/s, light pushes, CoM error
profile: a1_rw
backend: mujoco
params:
  speed: 0.2
  push_n: 15
sweep:
  grid:
    no_wheels: [false, true]
    com_error_mm: [0, 10]
  seeds: 10
  metrics:
    - completed
    - fell
    - time_s
    - distance_m
    - max_roll_error_rad
    - foot_lateral_error_max_m
    - min_foot_distance_m
    - foot_outside_top_s
    - wheel_speed_max_rpm
    - wheel_torque_saturation_frac
    - mpc_tick_ms.p99
