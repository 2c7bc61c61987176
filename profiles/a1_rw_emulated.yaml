# a1_rw as `quadcal emulate` plays it on this computer, reached on loopback. The emulator (MuJoCo and both
# protocols in Python, lockstep: one control period per command) takes about a control period to answer
# here, longer than the 0.5 ms `a1` waits; so this profile waits up to 5 ms for each answer. With 0.5 ms the
# client gives up first and then acts, tick after tick, on the answer to the command before the last (a
# one-tick delay; /link counts those ticks as behind_ticks).
inherits: a1_rw
name: a1_rw_emulated
description: Unitree A1 with the reaction-wheel module, played by the emulator on this computer
hardware:
  robot_host: 127.0.0.1
  can_interface: udp_multicast
  can_channel: 239.74.163.2     # an administratively scoped IPv4 group, on loopback (hop limit 0, from a1_rw)
  reply_wait_ms: 5.0
