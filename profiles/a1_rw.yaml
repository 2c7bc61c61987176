# Unitree A1 with the two-axis reaction-wheel module on its back (FACTS §2).
inherits: a1
name: a1_rw
description: Unitree A1 with the two-axis reaction-wheel module
model:
  wheel_module_mjcf: models/wheel_module.xml
wheels:
  - name: roll
    joint: roll_wheel_joint
    axis_in_base: [1.0, 0.0, 0.0]
    spin_inertia_kgm2: 1.89e-3
    torque_max_nm: 5.0
    speed_max_rpm: 1900.0       # the hardware run limit; the motors are rated 3800 RPM
  - name: pitch
    joint: pitch_wheel_joint
    axis_in_base: [0.0, 1.0, 0.0]
    spin_inertia_kgm2: 5.28e-3
    torque_max_nm: 5.0
    speed_max_rpm: 1900.0
hardware:
  can_interface: socketcan
  can_channel: can0
  can_bitrate: 1000000
  can_udp_hop_limit: 0       # udp_multicast only: 0 keeps the frames on this computer; raise it to bridge computers
  wheel_driver: odrive
  wheel_node_ids: [0, 1]
mpc:
  # Eq. 2.19: the roll reference leans by K_φ ρ_x against the roll wheel's momentum, so the legs take
  # back what the wheel absorbed before it saturates. Chosen on a tuning set (300 and 400 N, seeds 0-4, the
  # realistic robot with a fixed 0.5 ms compute time): median / worst peak roll 0.026 / 0.049 rad at -0.05,
  # 0.035 / 0.051 at 0, 0.042 / 0.068 at -0.1, no fall or safety stop; reported on seeds 10-14 (README).
  k_phi_rad_per_nms: -0.05
simulation:
  wheel_motors:
    # The wheel loop needs the drivers' speed faster than ODrive's 10 ms default (docs/REALISM.md §5), and
    # hardware.watchdog_ms (20) stops a run on wheel feedback older than that: set the ODrive's CAN encoder
    # message period to 2 ms (config.can.encoder_rate_ms in firmware 0.5.x), which this simulates.
    feedback_period_s: 0.002
