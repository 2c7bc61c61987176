<mujoco model="scene_box">
  <!-- A box to climb (thesis §3.6.5): its front face at x = 0.25 m and its top 0.2 m above the ground, the
       step the CI-MPC box-climb reference is made for. quadcal's run-cimpc resizes the `box` geom from the
       reference's step height and edge. -->
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001"/>
    <geom name="box" type="box" size="0.5 0.6 0.1" pos="0.75 0 0.1" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.6 0.45 0.3 1"/>
  </worldbody>
</mujoco>
