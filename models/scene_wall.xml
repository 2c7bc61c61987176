<mujoco model="scene_wall">
  <!-- A wall to lean on (thesis §3.6.6): its face at x = 0.27 m, so that a foot sphere of radius 0.02 m
       touches it with its centre at x = 0.25 m, the wall of the CI-MPC wall-lean reference. quadcal's
       run-cimpc places the `wall` geom from the reference's wall position. -->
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
    <geom name="wall" type="box" size="0.05 1 0.5" pos="0.32 0 0.5" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.55 0.55 0.6 1"/>
  </worldbody>
</mujoco>
