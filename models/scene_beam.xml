<mujoco model="scene_beam">
  <!-- A narrow beam (thesis §2.7.3; Lee et al. ICRA 2023: 6 cm x 3 m): top 0.3 m above the ground,
       starting at x = 0 and running along +x, with a start platform behind it. quadcal's beam-walk
       resizes the `beam` and `platform` geoms from its beam width, length and height options. -->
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
    <geom name="beam" type="box" size="1.5 0.03 0.15" pos="1.5 0 0.15" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.6 0.45 0.3 1"/>
    <geom name="platform" type="box" size="0.25 0.25 0.15" pos="-0.25 0 0.15" contype="0" conaffinity="1" condim="3" friction="1 0.005 0.0001" rgba="0.5 0.5 0.5 1"/>
  </worldbody>
</mujoco>
