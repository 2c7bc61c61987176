# Beam walk, wheels on vs off, 10 seeds with light random lateral pushes (15 N for 0.1 s every 1-2 s).
# quadcal sweep commands/beam_walk_seeds.yaml --workers 2   (2 grid points x 10 seeds = 20 runs)
command: beam-walk
description: wheel-assisted narrow trot vs the base MPC on a 6 cm x 3 m beam at 0.2 m/s, light pushes
profile: a1_rw
backend: mujoco
params:
  speed: 0.2
  push_newtons: 15
sweep:
  grid:
    no_wheels: [false, true]
  seeds: 10
  metrics:
    - completed
    - fell
    - distance_m
    - max_roll_error_rad
    - foot_lateral_error_max_m
    - wheel_speed_max_rpm
    - mpc_tick_ms.p99
