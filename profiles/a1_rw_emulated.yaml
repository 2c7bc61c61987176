# a1_rw as `quadcal emulate` plays it on this computer: the same robot, reached on loopback. The emulator
# (MuJoCo and both protocols in Python, lockstep: one control period per command) takes about a control
# period to answer here, where the robot answers within it; so this profile waits up to 10 ms for each
# answer. With the robot's 0.5 ms the client gives up first and then acts, tick after tick, on the answer to
# the command before the last (a one-tick delay; /link counts those ticks as behind_ticks).
inherits: a1_rw
name: a1_rw_emulated
description: Unitree A1 with the reaction-wheel module, played by the emulator on this computer
hardware:
  robot_host: 127.0.0.1
  can_interface: udp_multicast
  can_channel: ""
  reply_wait_ms: 10.0
