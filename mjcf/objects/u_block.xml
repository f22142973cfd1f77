<!-- U-block (novel): a 9 cm base with two 6 cm arms, 4 cm tall, lying flat. -->
<mujoco model="u_block">
  <default>
    <geom type="box" rgba="0.8 0.3 0.6 1" group="0" condim="4" contype="1" conaffinity="3"
          friction="1.0 0.005 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <body name="u_block">
      <freejoint/>
      <geom size="0.045 0.012 0.02" pos="0 -0.024 0" mass="0.05"/>
      <geom size="0.012 0.03 0.02" pos="-0.033 0.018 0" mass="0.025"/>
      <geom size="0.012 0.03 0.02" pos="0.033 0.018 0" mass="0.025"/>
    </body>
  </worldbody>
</mujoco>
