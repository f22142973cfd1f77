<!-- Long block 15 x 5 x 5 cm, long axis along its local x. Block X, Block Y and Block Z are this file
     turned (symjax.sim.objects): 15 cm is wider than the gripper's 11 cm opening, so only the grasp
     across the 5 cm side lifts it. -->
<mujoco model="block">
  <worldbody>
    <body name="block">
      <freejoint/>
      <geom type="box" size="0.075 0.025 0.025" mass="0.15" rgba="0.25 0.7 0.3 1" group="0" condim="4"
            contype="1" conaffinity="3" friction="1.0 0.005 0.0001" solref="0.01 1"
            solimp="0.95 0.99 0.001"/>
    </body>
  </worldbody>
</mujoco>
