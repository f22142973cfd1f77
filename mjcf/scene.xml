<!-- Tabletop world: the UR10e + gripper, a table whose top is z = 0, lights, and the top-down depth
     camera (the host moves it over the object; depth images are ray cast, not rendered). The object
     is attached by symjax.sim.scene with MjSpec. Open in the viewer: python -m mujoco.viewer -\-mjcf=mjcf/scene.xml -->
<mujoco model="symjax_scene">
  <include file="ur10e_gripper.xml"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3"/>
    <global offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <!-- mjx.ray needs at least one material in the model -->
    <material name="table_mat" rgba="0.55 0.42 0.3 1"/>
    <material name="floor_mat" rgba="0.2 0.22 0.25 1"/>
  </asset>
  <worldbody>
    <light pos="0.6 0 2.0" dir="0 0 -1" directional="true"/>
    <!-- the floor catches objects pushed off the table (conaffinity only: objects collide with
         it, the arm and gripper never do), so a fall ends 0.75 m down instead of never -->
    <geom name="floor" type="plane" size="3 3 0.1" pos="0 0 -0.75" material="floor_mat"
          contype="0" conaffinity="1" group="2" condim="3"/>
    <geom name="table" type="box" size="0.65 0.75 0.02" pos="0.75 0 -0.02" material="table_mat"
          contype="1" conaffinity="3" group="1" condim="4" friction="0.8 0.005 0.0001"
          solref="0.01 1" solimp="0.95 0.99 0.001"/>
    <camera name="depth_cam" mode="fixed" pos="0.7 0 0.6" xyaxes="0 -1 0 1 0 0" fovy="30"/>
    <camera name="overview" pos="2.0 -1.4 1.2" xyaxes="0.6 0.8 0 -0.35 0.26 0.9" fovy="45"/>
  </worldbody>
</mujoco>
