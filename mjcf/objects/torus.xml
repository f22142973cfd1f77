<!-- Torus (novel): a ring of 8 capsules, outer diameter 11.4 cm, 2.4 cm thick; does not roll. -->
<mujoco model="torus">
  <default>
    <geom rgba="0.9 0.6 0.1 1" group="0" condim="4" contype="1" conaffinity="3" friction="1.0 0.005 0.0001"
          solref="0.01 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <body name="torus">
      <freejoint/>
      <geom type="capsule" size="0.012" fromto="0.04500 0.00000 0 0.03182 0.03182 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="0.03182 0.03182 0 0.00000 0.04500 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="0.00000 0.04500 0 -0.03182 0.03182 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="-0.03182 0.03182 0 -0.04500 0.00000 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="-0.04500 0.00000 0 -0.03182 -0.03182 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="-0.03182 -0.03182 0 -0.00000 -0.04500 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="-0.00000 -0.04500 0 0.03182 -0.03182 0" mass="0.0125"/>
      <geom type="capsule" size="0.012" fromto="0.03182 -0.03182 0 0.04500 -0.00000 0" mass="0.0125"/>
    </body>
  </worldbody>
</mujoco>
