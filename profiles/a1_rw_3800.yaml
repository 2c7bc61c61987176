# The wheel module at its motors' rated 3800 RPM (FACTS §2) instead of the 1900 RPM hardware run limit of a1_rw:
# for simulated comparisons (the thesis ran its hardware at 1900 RPM and gives 3800 RPM as the motors' maximum).
inherits: a1_rw.yaml
name: a1_rw_3800
description: a1_rw with the wheel motors' rated 3800 RPM instead of the 1900 RPM hardware run limit
wheels:
  - name: roll
    joint: roll_wheel_joint
    axis_in_base: [1.0, 0.0, 0.0]
    spin_inertia_kgm2: 1.89e-3
    torque_max_nm: 5.0
    speed_max_rpm: 3800.0
  - name: pitch
    joint: pitch_wheel_joint
    axis_in_base: [0.0, 1.0, 0.0]
    spin_inertia_kgm2: 5.28e-3
    torque_max_nm: 5.0
    speed_max_rpm: 3800.0
