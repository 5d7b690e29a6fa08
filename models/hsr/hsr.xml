<!--
  Toyota HSR-B (Human Support Robot), written for jaxplan from the published facts of
  Toyota's `hsrb_description` (BSD-3-Clause-Clear); see README.md beside this file.
  Primitive shapes only: collision geoms are boxes, capsules and spheres (all of which MJX collides).

  Planning chain (8 DoF): base_x, base_y, base_yaw, arm_lift_joint, arm_flex_joint,
  arm_roll_joint, wrist_flex_joint, wrist_roll_joint.
  Coupled: torso_lift_joint = 0.5 * arm_lift_joint; the finger pads follow hand_motor_joint.
  Planner velocity / acceleration limits live in limits.json beside this file.
-->
<mujoco model="hsrb">
  <compiler angle="radian" autolimits="true"/>
  <!-- elliptic friction cones with impratio 10: a held object does not creep through the pads'
       grip (pyramidal cones let it slide ~1 cm during a carry); see jaxplan/rollout.py -->
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="hsr">
      <joint damping="1" armature="0.01"/>
      <geom type="box" contype="1" conaffinity="1" rgba="0.85 0.85 0.85 1" group="0"/>
      <position dampratio="1"/>
      <default class="hsr_base">
        <joint damping="5" armature="0"/>
      </default>
      <default class="hsr_dark">
        <geom rgba="0.2 0.2 0.22 1"/>
      </default>
      <default class="hsr_pad">
        <geom friction="1.5 0.02 0.001" condim="4" rgba="0.1 0.1 0.1 1" solref="0.004 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base_link" childclass="hsr">
      <inertial pos="0 0 0.15" mass="11.0" diaginertia="0.26812 0.26812 0.37125"/>
      <joint name="base_x" class="hsr_base" type="slide" axis="1 0 0"/>
      <joint name="base_y" class="hsr_base" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" class="hsr_base" type="hinge" axis="0 0 1"/>
      <!-- base housing: a regular octagon (four boxes) inscribed in the r 0.226 cylinder, z 0.02 .. 0.23 -->
      <geom name="base_housing_0" pos="0 0 0.125" size="0.2088 0.0865 0.105" class="hsr_dark"/>
      <geom name="base_housing_1" pos="0 0 0.125" size="0.2088 0.0865 0.105" euler="0 0 0.7853981633974483" class="hsr_dark"/>
      <geom name="base_housing_2" pos="0 0 0.125" size="0.2088 0.0865 0.105" euler="0 0 1.5707963267948966" class="hsr_dark"/>
      <geom name="base_housing_3" pos="0 0 0.125" size="0.2088 0.0865 0.105" euler="0 0 2.356194490192345" class="hsr_dark"/>
      <!-- rear column: x -0.181 .. 0.036, y +-0.181, z 0.14 .. 0.72 -->
      <geom name="base_column" pos="-0.0725 0 0.43" size="0.1085 0.181 0.29"/>

      <body name="arm_lift_link" pos="0 0 0.340" gravcomp="1">
        <inertial pos="0.112 0.034 -0.05" mass="1.28" diaginertia="0.00841 0.00514 0.00687"/>
        <joint name="arm_lift_joint" type="slide" axis="0 0 1" range="0 0.69" armature="1"/>
        <!-- shoulder block: x 0.047 .. 0.177, y -0.075 .. 0.143, z -0.140 .. 0.037 -->
        <geom name="shoulder" pos="0.112 0.034 -0.0515" size="0.065 0.109 0.0885"/>

        <body name="arm_flex_link" pos="0.141 0.078 0" gravcomp="1">
          <inertial pos="0.0025 0 0.17" mass="1.34" diaginertia="0.0142 0.0142 0.00181"/>
          <joint name="arm_flex_joint" type="hinge" axis="0 -1 0" range="-2.62 0" armature="0.2"/>
          <geom name="upper_arm" type="capsule" fromto="0 0 0 0.005 0 0.345" size="0.045"/>

          <body name="arm_roll_link" pos="0.005 0 0.345" gravcomp="1">
            <inertial pos="0 0 0" mass="0.25" diaginertia="0.0001 0.0001 0.0001"/>
            <joint name="arm_roll_joint" type="hinge" axis="0 0 1" range="-2.09 3.84" armature="0.05"/>

            <body name="wrist_flex_link" pos="0 0 0" gravcomp="1">
              <inertial pos="0 0 0.03" mass="0.68" diaginertia="0.00035 0.00035 0.00028"/>
              <joint name="wrist_flex_joint" type="hinge" axis="0 -1 0" range="-1.92 1.22" armature="0.05"/>
              <geom name="wrist_flex" type="capsule" fromto="0 0 0.01 0 0 0.05" size="0.017" class="hsr_dark"/>

              <body name="wrist_roll_link" pos="0 0 0" gravcomp="1">
                <inertial pos="-0.0075 0 0.094" mass="0.76" diaginertia="0.00119 0.00093 0.00105"/>
                <joint name="wrist_roll_joint" type="hinge" axis="0 0 1" range="-1.92 3.67" armature="0.02"/>
                <!-- wrist + hand base: x -0.047 .. 0.032, y +-0.051, z 0.048 .. 0.140 -->
                <geom name="wrist_roll" pos="-0.0075 0 0.094" size="0.0395 0.051 0.046"/>

                <!-- palm frame: +z approach, fingers open along +-y -->
                <body name="hand_palm_link" pos="0.012 0 0.1405" quat="0 0 0 1" gravcomp="1">
                  <inertial pos="0 0 -0.024" mass="0.15" diaginertia="0.00007 0.00004 0.00006"/>
                  <geom name="palm" pos="0 0 -0.024" size="0.018 0.030 0.024" class="hsr_dark"/>
                  <site name="hand_palm" pos="0 0 0" size="0.005" rgba="1 0 0 1" group="3"/>
                  <!-- the centre between the finger tips: where a grasped object sits -->
                  <site name="grasp_center" pos="0 0 0.06" size="0.005" rgba="0 1 0 1" group="3"/>

                  <!-- the gripper's one actuated DoF; the pads follow it (equality below) -->
                  <body name="hand_motor_dummy_link" gravcomp="1">
                    <inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
                    <joint name="hand_motor_joint" type="hinge" axis="1 0 0" range="-0.798 1.24" armature="0.005"/>
                  </body>

                  <!-- parallel pads: inner face at +-(0.002 + s), s = 0.053629 * hand_motor_joint -->
                  <body name="hand_l_finger_link" pos="0 0.002 0" gravcomp="1">
                    <inertial pos="0 0.012 0.045" mass="0.04" diaginertia="0.00003 0.00003 0.00001"/>
                    <joint name="hand_l_finger_joint" type="slide" axis="0 1 0" range="-0.05 0.07" armature="0.01" damping="2"/>
                    <geom name="hand_l_finger" pos="0 0.0125 0.025" size="0.02 0.0075 0.025"/>
                    <geom name="hand_l_pad" pos="0 0.01 0.07" size="0.02 0.01 0.02" class="hsr_pad"/>
                  </body>
                  <body name="hand_r_finger_link" pos="0 -0.002 0" gravcomp="1">
                    <inertial pos="0 -0.012 0.045" mass="0.04" diaginertia="0.00003 0.00003 0.00001"/>
                    <joint name="hand_r_finger_joint" type="slide" axis="0 -1 0" range="-0.05 0.07" armature="0.01" damping="2"/>
                    <geom name="hand_r_finger" pos="0 -0.0125 0.025" size="0.02 0.0075 0.025"/>
                    <geom name="hand_r_pad" pos="0 -0.01 0.07" size="0.02 0.01 0.02" class="hsr_pad"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <body name="torso_lift_link" pos="0 0 0.752" gravcomp="1">
        <inertial pos="-0.038 0 -0.3165" mass="3.42" diaginertia="0.09321 0.09455 0.01219"/>
        <joint name="torso_lift_joint" type="slide" axis="0 0 1" range="0 0.345" armature="0.5"/>
        <!-- torso: x -0.115 .. 0.039, y +-0.069, z -0.594 .. -0.039; only its upper 0.345 m
             (the torso's travel) can leave the rear column, so the collision box is that part -->
        <geom name="torso" pos="-0.038 0 -0.2115" size="0.077 0.069 0.1725"/>

        <body name="head_pan_link" pos="0 0 0" gravcomp="1">
          <inertial pos="0 0 0" mass="0.1" diaginertia="0.0001 0.0001 0.0001"/>
          <joint name="head_pan_joint" type="hinge" axis="0 0 1" range="-3.84 1.75" armature="0.05"/>

          <body name="head_tilt_link" pos="0.02 0 0" gravcomp="1">
            <inertial pos="-0.053 0 0.112" mass="2.7" diaginertia="0.02783 0.02561 0.01916"/>
            <joint name="head_tilt_joint" type="hinge" axis="0 -1 0" range="-1.57 0.52" armature="0.05"/>
            <!-- head incl. camera: x -0.150 .. 0.044, y -0.108 .. 0.110, z -0.026 .. 0.250 -->
            <geom name="head" pos="-0.053 0.001 0.112" size="0.097 0.109 0.138" class="hsr_dark"/>

            <!-- optical frame (z forward, x right, y down), URDF rpy -pi/2 0 -pi/2 -->
            <body name="head_rgbd_sensor_link" pos="-0.0798 0.022 0.2152" quat="0.5 -0.5 0.5 -0.5">
              <!-- MuJoCo cameras look along -z with +y up: the optical frame turned by pi about x.
                   fovy 45 deg at 640x480 gives about 58 deg horizontally (Xtion). -->
              <camera name="head_rgbd" pos="0 0 0" quat="0 1 0 0" fovy="45" resolution="640 480"/>
              <site name="head_rgbd_sensor" pos="0 0 0" size="0.005" group="3"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <!-- pairs that overlap by construction or can only meet through joints the planner holds still -->
    <exclude body1="arm_flex_link" body2="wrist_flex_link"/>
    <!-- the wrist's bounding box meets the upper arm's end 3 mm away from the wrist joint: any
         conservative approximation of the two always overlaps there, while Toyota's rounded
         wrist clears the arm -->
    <exclude body1="arm_flex_link" body2="wrist_roll_link"/>
    <!-- the upper arm passes 3.2 cm beside the head when vertical and only swings forward, away
         from it: the real shapes never meet, their conservative spheres would -->
    <exclude body1="arm_flex_link" body2="head_tilt_link"/>
    <exclude body1="wrist_roll_link" body2="hand_l_finger_link"/>
    <exclude body1="wrist_roll_link" body2="hand_r_finger_link"/>
    <exclude body1="hand_l_finger_link" body2="hand_r_finger_link"/>
    <exclude body1="base_link" body2="head_tilt_link"/>
    <exclude body1="torso_lift_link" body2="head_tilt_link"/>
  </contact>

  <equality>
    <joint name="torso_coupling" joint1="torso_lift_joint" joint2="arm_lift_joint" polycoef="0 0.5 0 0 0"/>
    <!-- stiff finger couplings (solref 0.005): the squeeze reaches the pads without the fingers
         yielding sideways while the object is carried -->
    <joint name="hand_l_coupling" joint1="hand_l_finger_joint" joint2="hand_motor_joint" polycoef="0 0.053629 0 0 0" solref="0.005 1"/>
    <joint name="hand_r_coupling" joint1="hand_r_finger_joint" joint2="hand_motor_joint" polycoef="0 0.053629 0 0 0" solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="base_x" joint="base_x" class="hsr" kp="40000" forcerange="-2000 2000"/>
    <position name="base_y" joint="base_y" class="hsr" kp="40000" forcerange="-2000 2000"/>
    <position name="base_yaw" joint="base_yaw" class="hsr" kp="4000" forcerange="-500 500"/>
    <position name="arm_lift_joint" joint="arm_lift_joint" class="hsr" kp="20000" forcerange="-1000 1000"/>
    <position name="arm_flex_joint" joint="arm_flex_joint" class="hsr" kp="1500" forcerange="-300 300"/>
    <position name="arm_roll_joint" joint="arm_roll_joint" class="hsr" kp="300" forcerange="-100 100"/>
    <position name="wrist_flex_joint" joint="wrist_flex_joint" class="hsr" kp="300" forcerange="-100 100"/>
    <position name="wrist_roll_joint" joint="wrist_roll_joint" class="hsr" kp="120" forcerange="-50 50"/>
    <position name="head_pan_joint" joint="head_pan_joint" class="hsr" kp="100" forcerange="-30 30"/>
    <position name="head_tilt_joint" joint="head_tilt_joint" class="hsr" kp="100" forcerange="-30 30"/>
    <position name="hand_motor_joint" joint="hand_motor_joint" class="hsr" kp="5" forcerange="-2.5 2.5"/>
  </actuator>
</mujoco>
