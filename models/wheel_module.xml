<mujoco model="rw_module">
  <!-- Two-axis reaction-wheel module on the A1's back (quadcal FACTS §2): box 300 x 210 x 100 mm,
       2.28 kg without wheels; roll wheel (spin axis x) r 7.6 cm, 1.13 kg, spin inertia 1.89e-3 kg m^2;
       pitch wheel (spin axis y) r 8.5 cm, 1.30 kg, spin inertia 5.28e-3 kg m^2. Total 4.71 kg.
       The body `rw_module` is attached to the trunk at `pos` (trunk frame) by quadcal's model builder. -->
  <worldbody>
    <body name="rw_module" pos="0 0 0.107">
      <inertial pos="0 0 0" mass="2.28" diaginertia="0.010279 0.018999 0.025479"/>
      <geom name="rw_module_box" type="box" size="0.15 0.105 0.05" contype="1" conaffinity="0" rgba="0.8 0.5 0.1 1"/>
      <body name="roll_wheel" pos="-0.08 0 0.035">
        <inertial pos="0 0 0" mass="1.13" diaginertia="1.89e-3 0.000945 0.000945"/>
        <joint name="roll_wheel_joint" type="hinge" axis="1 0 0" damping="0" armature="0"/>
        <geom name="roll_wheel_geom" type="cylinder" size="0.076 0.008" quat="0.7071068 0 0.7071068 0" contype="0" conaffinity="0" rgba="0.2 0.6 0.9 1"/>
      </body>
      <body name="pitch_wheel" pos="0.06 0 0.04">
        <inertial pos="0 0 0" mass="1.30" diaginertia="0.00264 5.28e-3 0.00264"/>
        <joint name="pitch_wheel_joint" type="hinge" axis="0 1 0" damping="0" armature="0"/>
        <geom name="pitch_wheel_geom" type="cylinder" size="0.085 0.008" quat="0.7071068 0.7071068 0 0" contype="0" conaffinity="0" rgba="0.9 0.3 0.3 1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="roll_wheel_motor" joint="roll_wheel_joint" ctrlrange="-5 5" ctrllimited="true"/>
    <motor name="pitch_wheel_motor" joint="pitch_wheel_joint" ctrlrange="-5 5" ctrllimited="true"/>
  </actuator>
  <sensor>
    <jointvel name="roll_wheel_speed" joint="roll_wheel_joint"/>
    <jointvel name="pitch_wheel_speed" joint="pitch_wheel_joint"/>
  </sensor>
</mujoco>
