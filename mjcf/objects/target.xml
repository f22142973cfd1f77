<!-- Stacking target: an 8 x 8 cm block, heavy so pushes barely move it; symjax.sim.scene sets its height. -->
<mujoco model="target">
  <worldbody>
    <body name="target">
      <freejoint/>
      <geom name="target_geom" type="box" size="0.04 0.04 0.03" mass="1.0" rgba="0.5 0.5 0.5 1" group="0"
            condim="4" contype="1" conaffinity="3" friction="1.0 0.005 0.0001" solref="0.01 1"
            solimp="0.95 0.99 0.001"/>
    </body>
  </worldbody>
</mujoco>
