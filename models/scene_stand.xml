<mujoco model="scene_stand">
  <!-- A test stand: the trunk welded to the world 0.6 m above flat ground, level, so the legs hang free of the
       floor (quadcal identify-sensors and identify-actuators). The weld's time constant is the shortest MuJoCo
       advises at the 0.5 ms physics step (2 steps), so the trunk barely yields to the swinging legs. -->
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
  </worldbody>
  <equality>
    <weld name="stand" body1="trunk" relpose="0 0 -0.6 1 0 0 0" solref="0.001 1" solimp="0.99 0.999 0.001"/>
  </equality>
</mujoco>
