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
  # The realistic robot (`--sim realistic`, the default; `--sim ideal` ignores all below). Sources: docs/REALISM.md
  # section §n; [DS] vendor spec, [SDK] vendor code, [MEAS] measured by someone, [SIM] another simulator's choice,
  # [DER] derived, [NONE] assumed (measure it on your robot). A pair [lo, hi] is drawn uniformly once per run from --seed.
  imu:
    gyro_noise_std_rad_s: 0.01               # [NONE] between MEMS datasheet class and EKF tunings (§3)
    gyro_bias_std_rad_s: 0.005               # [NONE] turn-on bias, drawn per run per axis
    gyro_bias_walk_rad_s_per_sqrt_s: 2.0e-4  # [SIM] Cerberus gyr_w (§3)
    acc_noise_std_m_s2: 0.1                  # [NONE] MEMS class at 1 kHz (§3)
    acc_bias_std_m_s2: 0.05                  # [NONE] turn-on bias, drawn per run per axis
    acc_bias_walk_m_s2_per_sqrt_s: 4.0e-4    # [SIM] Cerberus acc_w (§3)
    filter_gain_per_s: 1.0                   # [NONE] onboard filter unpublished: tilt pulled to gravity at this rate
    filter_acc_window_m_s2: 1.0              # [NONE] the filter trusts acc only within g ± this (free fall: gyro only)
  encoders:
    position_quantum_rad: 4.2e-5             # [DER] 2π/(16384·9.1), A1 motor protocol (§2)
    velocity_quantum_rad_s: 8.6e-4           # [DER] rotor W×128, /9.1 (§2)
    velocity_noise_std_rad_s: 0.02           # [NONE] "very noisy" (Cerberus), no σ published (§2)
    torque_quantum_nm: 0.036                 # [DER] tauEst T×256 on the rotor, ×9.1 (§1)
    torque_noise_std_nm: 0.05                # [NONE] (§1)
    torque_constant_error_range: [-0.05, 0.05]  # [NONE] tauEst scale error per motor
  foot_sensors:            # raw = scale·F_z + offset + drift + noise, int16 (§4)
    scale_raw_per_n: [4.0, 6.0]              # [NONE] unknown on the A1; drawn per foot
    offset_raw: [-22.0, -1.0]                # [MEAS] unloaded readings −1 to −22 (§4)
    drift_walk_raw_per_sqrt_s: 0.5           # [MEAS] "drift around a lot"; size [NONE]
    noise_std_raw: 2.0                       # [NONE]
    saturation_raw: 1500.0                   # [NONE] pad pressure range
  joint_actuators:
    peak_torque_nm: 33.5                     # [DS] (§1)
    no_load_speed_rad_s: 21.0                # [DS] 21 rad/s; linear envelope as Isaac Lab's DCMotor [SIM] (§1)
    coulomb_friction_nm: 0.2                 # [SIM] frictionloss 0.2 in three models (§1)
    viscous_friction_nm_s_per_rad: 0.01     # [SIM] unitree_ros / unitree_mujoco damping (§1)
    armature_kgm2: 0.01                      # [SIM] menagerie, unitree_mujoco; [DER] 9.3e-3 from the Go1 rotor (§1)
    strength_scale_range: [0.9, 1.1]         # [SIM] RMA, walk-these-ways; drawn per motor
  wheel_motors:
    current_bandwidth_rad_s: 1000.0          # [SDK] ODrive current_control_bandwidth default (§5)
    no_load_speed_rad_s: 398.0               # [DS] 3800 RPM rated (FACTS §2)
    bearing_friction_nm: 0.005               # [NONE] measure by a spin-down test (§5)
    feedback_period_s: 0.01                  # [SDK] ODrive encoder estimates every 10 ms by default (§5)
  timing:
    state_latency_s: 0.0005                  # [NONE] 1–2 ms round trip assumed (§5)
    command_latency_s: 0.0005                # [NONE]
    can_frame_bits: 125                      # [DER] 111–135 bits per 8-byte frame; time = bits / hardware.can_bitrate
    compute: measured                        # measured | fixed_ms | none: the step's own time delays its command
    compute_fixed_ms: 0.0                    # with compute: fixed_ms
  contact:
    ground_friction_range: [0.6, 0.85]       # [handbook] rubber on dry concrete, kinetic (§7); drawn per run
    foot_solref_timeconst_s: 0.02            # [NONE] pad compliance: about 1.6 mm sink at the standing load
    self_collision: true                     # legs with legs and with the trunk (§8)
