# The narrowest beam the wheel-assisted narrow trot still crosses, without and with the light pushes of
# beam_walk_seeds.yaml (seed 0), 3 m at 0.2 m/s.
# quadcal sweep commands/beam_walk_width.yaml --workers 2
command: beam-walk
description: wheel-assisted narrow trot across beams 6 cm down to 1 cm wide, without and with 15 N pushes
profile: a1_rw
backend: mujoco
params:
  speed: 0.2
sweep:
  grid:
    beam_width: [0.06, 0.05, 0.04, 0.03, 0.025, 0.02, 0.015, 0.01]
    push_n: [0, 15]
  metrics:
    - completed
    - fail_reason
    - distance_m
    - max_roll_error_rad
    - foot_lateral_error_max_m
    - min_foot_distance_m
    - foot_outside_top_s
    - wheel_speed_max_rpm
