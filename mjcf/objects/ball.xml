<!-- Ball: a 6 cm sphere; rolls on after a push. -->
<mujoco model="ball">
  <worldbody>
    <body name="ball">
      <freejoint/>
      <geom type="sphere" size="0.03" mass="0.1" rgba="0.85 0.2 0.2 1" group="0" condim="4" contype="1" conaffinity="3"
            friction="1.0 0.005 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </body>
  </worldbody>
</mujoco>
