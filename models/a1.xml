<mujoco model="a1">
  <!-- Unitree A1 from the official a1_description mass properties and kinematics (quadcal FACTS §1).
       Leg order FR, FL, RR, RL; joints hip (x axis), thigh (y), calf (y). Simple collision shapes, no meshes. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" integrator="implicitfast" cone="elliptic" impratio="100"/>
  <default>
    <joint damping="1" armature="0.01"/>
    <geom contype="1" conaffinity="0" rgba="0.25 0.25 0.28 1"/>
    <default class="foot"><geom type="sphere" size="0.02" condim="6" friction="0.8 0.02 0.01" rgba="0.1 0.1 0.1 1"/></default>
    <motor ctrlrange="-33.5 33.5" ctrllimited="true"/>
  </default>
  <worldbody>
    <body name="trunk" pos="0 0 0.3">
      <freejoint name="root"/>
      <inertial pos="0 0.0041 -0.0005" mass="6.0" fullinertia="0.0158533 0.0377999 0.0456542 -3.66e-05 -6.11e-05 -2.75e-05"/>
      <geom name="trunk_box" type="box" size="0.1335 0.097 0.057" rgba="0.35 0.35 0.4 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <body name="FR_hip" pos="0.1805 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" mass="0.696" diaginertia="4.69246e-4 8.0749e-4 5.52929e-4"/>
        <joint name="FR_hip_joint" axis="1 0 0" range="-0.802851 0.802851" actuatorfrcrange="-33.5 33.5"/>
        <geom name="FR_hip_geom" type="cylinder" size="0.046 0.02" quat="0.7071068 0.7071068 0 0"/>
        <body name="FR_thigh" pos="0 -0.0838 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 0 0.000343869 0"/>
          <joint name="FR_thigh_joint" axis="0 1 0" range="-1.047198 4.188790" actuatorfrcrange="-33.5 33.5"/>
          <geom name="FR_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.18"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="FR_calf_joint" axis="0 1 0" range="-2.696534 -0.916298" actuatorfrcrange="-33.5 33.5"/>
            <geom name="FR_calf_geom" type="capsule" size="0.01" fromto="0 0 -0.02 0 0 -0.17"/>
            <body name="FR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="FR_foot_geom" class="foot"/>
              <site name="FR_foot_site" pos="0 0 0" size="0.021" type="sphere" rgba="0 0 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.1805 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" mass="0.696" diaginertia="4.69246e-4 8.0749e-4 5.52929e-4"/>
        <joint name="FL_hip_joint" axis="1 0 0" range="-0.802851 0.802851" actuatorfrcrange="-33.5 33.5"/>
        <geom name="FL_hip_geom" type="cylinder" size="0.046 0.02" quat="0.7071068 0.7071068 0 0"/>
        <body name="FL_thigh" pos="0 0.0838 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 0 0.000343869 0"/>
          <joint name="FL_thigh_joint" axis="0 1 0" range="-1.047198 4.188790" actuatorfrcrange="-33.5 33.5"/>
          <geom name="FL_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.18"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="FL_calf_joint" axis="0 1 0" range="-2.696534 -0.916298" actuatorfrcrange="-33.5 33.5"/>
            <geom name="FL_calf_geom" type="capsule" size="0.01" fromto="0 0 -0.02 0 0 -0.17"/>
            <body name="FL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="FL_foot_geom" class="foot"/>
              <site name="FL_foot_site" pos="0 0 0" size="0.021" type="sphere" rgba="0 0 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.1805 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" mass="0.696" diaginertia="4.69246e-4 8.0749e-4 5.52929e-4"/>
        <joint name="RR_hip_joint" axis="1 0 0" range="-0.802851 0.802851" actuatorfrcrange="-33.5 33.5"/>
        <geom name="RR_hip_geom" type="cylinder" size="0.046 0.02" quat="0.7071068 0.7071068 0 0"/>
        <body name="RR_thigh" pos="0 -0.0838 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 0 0.000343869 0"/>
          <joint name="RR_thigh_joint" axis="0 1 0" range="-1.047198 4.188790" actuatorfrcrange="-33.5 33.5"/>
          <geom name="RR_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.18"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="RR_calf_joint" axis="0 1 0" range="-2.696534 -0.916298" actuatorfrcrange="-33.5 33.5"/>
            <geom name="RR_calf_geom" type="capsule" size="0.01" fromto="0 0 -0.02 0 0 -0.17"/>
            <body name="RR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="RR_foot_geom" class="foot"/>
              <site name="RR_foot_site" pos="0 0 0" size="0.021" type="sphere" rgba="0 0 0 0"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.1805 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" mass="0.696" diaginertia="4.69246e-4 8.0749e-4 5.52929e-4"/>
        <joint name="RL_hip_joint" axis="1 0 0" range="-0.802851 0.802851" actuatorfrcrange="-33.5 33.5"/>
        <geom name="RL_hip_geom" type="cylinder" size="0.046 0.02" quat="0.7071068 0.7071068 0 0"/>
        <body name="RL_thigh" pos="0 0.0838 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" fullinertia="5.529065e-3 5.139339e-3 1.367788e-3 0 0.000343869 0"/>
          <joint name="RL_thigh_joint" axis="0 1 0" range="-1.047198 4.188790" actuatorfrcrange="-33.5 33.5"/>
          <geom name="RL_thigh_geom" type="capsule" size="0.015" fromto="0 0 0 0 0 -0.18"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="2.997972e-3 3.014022e-3 3.2426e-5 0 -1.41163e-4 0"/>
            <joint name="RL_calf_joint" axis="0 1 0" range="-2.696534 -0.916298" actuatorfrcrange="-33.5 33.5"/>
            <geom name="RL_calf_geom" type="capsule" size="0.01" fromto="0 0 -0.02 0 0 -0.17"/>
            <body name="RL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-6 9.6e-6 9.6e-6"/>
              <geom name="RL_foot_geom" class="foot"/>
              <site name="RL_foot_site" pos="0 0 0" size="0.021" type="sphere" rgba="0 0 0 0"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="FR_hip_motor" joint="FR_hip_joint"/>
    <motor name="FR_thigh_motor" joint="FR_thigh_joint"/>
    <motor name="FR_calf_motor" joint="FR_calf_joint"/>
    <motor name="FL_hip_motor" joint="FL_hip_joint"/>
    <motor name="FL_thigh_motor" joint="FL_thigh_joint"/>
    <motor name="FL_calf_motor" joint="FL_calf_joint"/>
    <motor name="RR_hip_motor" joint="RR_hip_joint"/>
    <motor name="RR_thigh_motor" joint="RR_thigh_joint"/>
    <motor name="RR_calf_motor" joint="RR_calf_joint"/>
    <motor name="RL_hip_motor" joint="RL_hip_joint"/>
    <motor name="RL_thigh_motor" joint="RL_thigh_joint"/>
    <motor name="RL_calf_motor" joint="RL_calf_joint"/>
  </actuator>
  <sensor>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <accelerometer name="imu_acc" site="imu"/>
    <touch name="FR_foot_touch" site="FR_foot_site"/>
    <touch name="FL_foot_touch" site="FL_foot_site"/>
    <touch name="RR_foot_touch" site="RR_foot_site"/>
    <touch name="RL_foot_touch" site="RL_foot_site"/>
  </sensor>
</mujoco>
