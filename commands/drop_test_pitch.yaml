# Drop test (thesis §2.7.2): released from 0.5 m pitched 0.6 rad; the wheels turn it upright in mid-air.
command: drop-test
description: pitch 0.6 rad from 0.5 m, reaction wheels on
profile: a1_rw
backend: mujoco
params:
  height: 0.5
  roll: 0.0
  pitch: 0.6
