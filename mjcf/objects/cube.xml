<!-- Cube: 5 cm, lifts with either grasp. -->
<mujoco model="cube">
  <worldbody>
    <body name="cube">
      <freejoint/>
      <geom type="box" size="0.025 0.025 0.025" mass="0.1" rgba="0.2 0.45 0.85 1" group="0" condim="4" contype="1"
            conaffinity="3" friction="1.0 0.005 0.0001" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </body>
  </worldbody>
</mujoco>
