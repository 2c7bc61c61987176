# Contact-implicit MPC trot in place on the bare A1 in MuJoCo for 10 s (thesis §3.6.4), horizon 2.
command: run-cimpc
description: CI-MPC trot in place, 10 s, horizon 2, eq. 3.32 force tracking
profile: a1
backend: mujoco
params:
  policy: trot
  duration: 10
