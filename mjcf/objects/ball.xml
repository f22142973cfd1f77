<!-- Ball: a 6 cm hard sphere; rolls on after a push and comes to rest.
     priority="1" gives its friction (0.5) to every contact it makes, in place of MuJoCo's
     maximum of the two geoms' values: with the pads' 1.5 and the table's 0.8, pad and table
     friction together (product above 1) locked the rolling ball against the table, and the push
     dragged it under forces of 100-200 N. condim 6 adds rolling friction (0.0005 m): after a
     20 cm push the ball rolls on about 10 cm and stops before the primitive ends (without it, it
     rolled on at 0.15 m/s). -->
<mujoco model="ball">
  <worldbody>
    <body name="ball">
      <freejoint/>
      <geom type="sphere" size="0.03" mass="0.1" rgba="0.85 0.2 0.2 1" group="0" condim="6" priority="1"
            contype="1" conaffinity="3" friction="0.5 0.005 0.0005" solref="0.01 1" solimp="0.95 0.99 0.001"/>
    </body>
  </worldbody>
</mujoco>
