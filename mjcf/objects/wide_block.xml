<!-- Wide block (novel): three 3 cm boxes side by side, 9 x 6 x 4 cm, narrower than the opening both ways. -->
<mujoco model="wide_block">
  <default>
    <geom type="box" size="0.015 0.03 0.02" rgba="0.9 0.85 0.2 1" group="0" condim="4" contype="1"
          conaffinity="3" friction="1.0 0.005 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"
          mass="0.04"/>
  </default>
  <worldbody>
    <body name="wide_block">
      <freejoint/>
      <geom pos="-0.03 0 0"/>
      <geom pos="0 0 0"/>
      <geom pos="0.03 0 0"/>
    </body>
  </worldbody>
</mujoco>
