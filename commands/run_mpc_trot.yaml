# Trot at 0.3 m/s for 10 s on flat ground under the wheel-assisted convex MPC, MPC every 1 kHz tick.
command: run-mpc
description: 10 s trot at 0.3 m/s, wheels on
profile: a1_rw
backend: mujoco
params:
  gait: trot
  speed: 0.3
  duration: 10.0
