# Drop test (thesis §2.7.2): released from 0.5 m rolled 0.6 rad; the wheels turn it upright in mid-air.
command: drop-test
description: roll 0.6 rad from 0.5 m, reaction wheels on
profile: a1_rw
backend: mujoco
params:
  height: 0.5
  roll: 0.6
  pitch: 0.0
