# Impulse disturbance (thesis §2.7.1, Fig. 2.3): trot at 0.3 m/s, a 0.05 s push along body y at t = 3.6 s,
# base MPC (no_wheels: true) against the wheel-assisted MPC, from 300 N in 50 N steps to 700 N, each on the
# held-out seeds 10-14 (K_φ was chosen on seeds 0-4 at 300 and 400 N). A run survives when it neither fell nor
# safety-stopped; the table over seeds gives per force and controller the median and worst peak roll.
# quadcal sweep commands/run_mpc_impulse_sweep.yaml --workers 2     (9 forces x 2 controllers x 5 seeds = 90 runs)
command: run-mpc
description: impulse sweep, base vs wheel-assisted convex MPC, 5 held-out seeds per force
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
    seed: [10, 11, 12, 13, 14]
  metrics:
    - survived
    - fell
    - safety_stop
    - peak_roll_error_rad
    - peak_pitch_error_rad
    - recovery_time_s
    - wheel_speed_max_rpm
