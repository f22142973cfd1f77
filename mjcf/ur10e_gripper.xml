<!-- UR10e from primitive geoms (kinematics = UR10e DH, link masses and limits from the datasheet)
     with a parallel-jaw gripper: wrist force/torque site, two slide fingers, touch sites on both pads.
     Touch sites are thin slabs on the inner pad faces (not the pad bottoms), so they read
     what is held, not what a pad presses on. Only the gripper collides (arm links are contype 0), with objects and the table: generated
     (CNMP) trajectories can reach below the table top, and the table must stop them. -->
<mujoco model="ur10e_gripper">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="1" solver="Newton"
          iterations="10" ls_iterations="10"/>

  <default>
    <default class="ur10e">
      <joint axis="0 1 0" range="-6.28319 6.28319" armature="0.1" damping="5"/>
      <geom type="capsule" contype="0" conaffinity="0" group="2" rgba="0.7 0.72 0.75 1"/>
      <position ctrlrange="-6.2831 6.2831" kp="3000" kv="300" forcerange="-330 330"/>
      <default class="size3_limited">
        <joint range="-3.1415 3.1415"/>
        <position ctrlrange="-3.1415 3.1415" forcerange="-150 150"/>
      </default>
      <default class="wrist">
        <joint armature="0.05"/>
        <position kp="1000" kv="100" forcerange="-56 56"/>
      </default>
    </default>
    <default class="gripper">
      <geom contype="2" conaffinity="1" group="3" condim="4" solref="0.01 1" solimp="0.95 0.99 0.001"
            friction="1.5 0.005 0.0001" rgba="0.15 0.15 0.17 1"/>
      <joint type="slide" range="0 0.055" armature="0.01" damping="2"/>
      <position ctrlrange="0 0.055" kp="300" kv="10" forcerange="-40 40"/>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0" quat="0 0 0 -1" gravcomp="1">
      <geom name="pedestal" type="box" size="0.09 0.09 0.04" pos="0 0 0.04" mass="4.0" group="2"
            contype="0" conaffinity="0" rgba="0.3 0.3 0.32 1"/>
      <body name="shoulder_link" pos="0 0 0.1807" gravcomp="1">
        <joint name="shoulder_pan_joint" class="ur10e" axis="0 0 1"/>
        <geom class="ur10e" size="0.075" fromto="0 0 -0.1 0 0 0.08" mass="7.778"/>
        <body name="upper_arm_link" pos="0 0.176 0" quat="1 0 1 0" gravcomp="1">
          <joint name="shoulder_lift_joint" class="ur10e"/>
          <geom class="ur10e" size="0.07" fromto="0 0 0 0 0 0.6127" mass="12.93"/>
          <body name="forearm_link" pos="0 -0.137 0.6127" gravcomp="1">
            <joint name="elbow_joint" class="size3_limited"/>
            <geom class="ur10e" size="0.055" fromto="0 0 0 0 0 0.57155" mass="3.87"/>
            <body name="wrist_1_link" pos="0 0 0.57155" quat="1 0 1 0" gravcomp="1">
              <joint name="wrist_1_joint" class="wrist"/>
              <geom class="ur10e" size="0.046" fromto="0 0 0 0 0.12 0" mass="1.96"/>
              <body name="wrist_2_link" pos="0 0.13515 0" gravcomp="1">
                <joint name="wrist_2_joint" class="wrist" axis="0 0 1"/>
                <geom class="ur10e" size="0.046" fromto="0 0 0 0 0 0.11" mass="1.96"/>
                <body name="wrist_3_link" pos="0 0 0.11985" gravcomp="1">
                  <joint name="wrist_3_joint" class="wrist"/>
                  <geom class="ur10e" size="0.045" fromto="0 0 0 0 0.1 0" mass="0.202"/>
                  <body name="flange" pos="0 0.11655 0" quat="-1 1 0 0" gravcomp="1">
                    <!-- z of the flange frame is the tool axis; the F/T site sits between wrist_3 and
                         the gripper, so it reads the gripper, the fingers and any payload. -->
                    <site name="ft_site" pos="0 0 0" size="0.01" group="4"/>
                    <body name="gripper" pos="0 0 0" gravcomp="1">
                      <geom name="coupling" type="box" size="0.035 0.035 0.006" pos="0 0 0.006"
                            mass="0.1" contype="0" conaffinity="0" group="2" rgba="0.2 0.2 0.2 1"/>
                      <geom name="palm" class="gripper" type="box" size="0.04 0.075 0.02"
                            pos="0 0 0.032" mass="0.6"/>
                      <site name="tcp" pos="0 0 0.097" size="0.006" group="4" rgba="1 0 0 1"/>
                      <body name="finger_left" pos="0 0 0" gravcomp="1">
                        <joint name="finger_left_joint" class="gripper" axis="0 1 0"/>
                        <geom name="pad_left" class="gripper" type="box" size="0.02 0.008 0.045"
                              pos="0 0.008 0.097" mass="0.1"/>
                        <site name="touch_left" type="box" size="0.021 0.003 0.043"
                              pos="0 0.002 0.1" group="4" rgba="0 1 0 0.2"/>
                      </body>
                      <body name="finger_right" pos="0 0 0" gravcomp="1">
                        <joint name="finger_right_joint" class="gripper" axis="0 -1 0"/>
                        <geom name="pad_right" class="gripper" type="box" size="0.02 0.008 0.045"
                              pos="0 -0.008 0.097" mass="0.1"/>
                        <site name="touch_right" type="box" size="0.021 0.003 0.043"
                              pos="0 -0.002 0.1" group="4" rgba="0 1 0 0.2"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="finger_left" body2="finger_right"/>
    <exclude body1="gripper" body2="finger_left"/>
    <exclude body1="gripper" body2="finger_right"/>
  </contact>

  <actuator>
    <position name="shoulder_pan" class="ur10e" joint="shoulder_pan_joint"/>
    <position name="shoulder_lift" class="ur10e" joint="shoulder_lift_joint"/>
    <position name="elbow" class="size3_limited" joint="elbow_joint"/>
    <position name="wrist_1" class="wrist" joint="wrist_1_joint"/>
    <position name="wrist_2" class="wrist" joint="wrist_2_joint"/>
    <position name="wrist_3" class="wrist" joint="wrist_3_joint"/>
    <position name="finger_left" class="gripper" joint="finger_left_joint"/>
    <position name="finger_right" class="gripper" joint="finger_right_joint"/>
  </actuator>

  <sensor>
    <force name="wrist_force" site="ft_site"/>
    <torque name="wrist_torque" site="ft_site"/>
    <touch name="touch_left" site="touch_left"/>
    <touch name="touch_right" site="touch_right"/>
    <framepos name="tcp_pos" objtype="site" objname="tcp"/>
  </sensor>
</mujoco>
