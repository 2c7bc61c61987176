# Bare Unitree A1. Every key is optional except `name`; defaults are the A1 values in FACTS §1.
name: a1
description: Unitree A1, no wheel module
model:
  robot_mjcf: models/a1.xml
  scene_mjcf: models/scene_flat.xml
mass_properties:
  com_offset_in_base_m: [0.0, 0.0, 0.0]   # calibration writes the measured CoM shift here
limits:
  torque_nm: 33.5
  velocity_rad_s: 21.0
  hip_rad: [-0.802851, 0.802851]
  thigh_rad: [-1.047198, 4.188790]
  calf_rad: [-2.696534, -0.916298]
  position_margin_rad: 0.1
gains:
  joint_kp_nm_per_rad: 60.0
  joint_kd_nm_s_per_rad: 2.0
  lock_kp_nm_per_rad: 150.0
  lock_kd_nm_s_per_rad: 4.0
  swing_kp_n_per_m: [700.0, 700.0, 700.0]
  swing_kd_n_s_per_m: [20.0, 20.0, 20.0]
  stand_q_rad: [0.0, 0.9, -1.8]
hardware:
  robot_host: 192.168.123.10
  robot_port: 8007
  local_port: 8080
  watchdog_ms: 20.0
  reply_wait_ms: 0.5       # how long a tick waits for the answer to its command before going on
  realtime_priority: 40    # SCHED_FIFO for the control loop while on the robot (needs root); 0: off
control:
  control_dt_s: 0.001
  friction_mu: 0.6
simulation:            # ground truth only MuJoCo applies; controllers never read it
  physics_dt_s: 0.0005
  payloads: []
