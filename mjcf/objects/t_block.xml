<!-- T-block (novel): a 9 x 3 cm bar with a 6 cm stem, 4 cm tall, lying flat. -->
<mujoco model="t_block">
  <default>
    <geom type="box" rgba="0.1 0.7 0.7 1" group="0" condim="4" contype="1" conaffinity="3"
          friction="1.0 0.005 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <body name="t_block">
      <freejoint/>
      <geom size="0.045 0.015 0.02" pos="0 0.03 0" mass="0.06"/>
      <geom size="0.015 0.03 0.02" pos="0 -0.015 0" mass="0.04"/>
    </body>
  </worldbody>
</mujoco>
