<?xml version="1.0"?>
<!-- Toyota HSR-B kinematics for jaxplan, written from the facts in docs/hsr.md
     (numbers from Toyota hsrb_description / hsrb_moveit_config, BSD-3-Clause-Clear).
     Primitive shapes only; no Toyota meshes. The holonomic base is modelled as
     slide x, slide y, hinge yaw. The wrist force-torque sensor frames (identity) are
     omitted: hand_palm_link sits directly on wrist_roll_link. torso_lift_joint mimics
     0.5 x arm_lift_joint. Gripper fingers are omitted; hand_motor_joint drives a dummy link. -->
<robot name="hsrb">
  <link name="world"/>
  <link name="base_x_link"/>
  <link name="base_y_link"/>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <mass value="11"/>
      <inertia ixx="0.287126" ixy="0" ixz="0" iyy="0.287126" iyz="0" izz="0.280918"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.226" length="0.21"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.226" length="0.21"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.0725 0 0.43" rpy="0 0 0"/>
      <geometry><box size="0.217 0.362 0.58"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0725 0 0.43" rpy="0 0 0"/>
      <geometry><box size="0.217 0.362 0.58"/></geometry>
    </collision>
  </link>
  <link name="arm_lift_link">
    <inertial>
      <origin xyz="0.112 0.034 -0.0515" rpy="0 0 0"/>
      <mass value="1.28"/>
      <inertia ixx="0.00841099" ixy="0" ixz="0" iyy="0.00514443" iyz="0" izz="0.00687189"/>
    </inertial>
    <visual>
      <origin xyz="0.112 0.034 -0.0515" rpy="0 0 0"/>
      <geometry><box size="0.13 0.218 0.177"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.112 0.034 -0.0515" rpy="0 0 0"/>
      <geometry><box size="0.13 0.218 0.177"/></geometry>
    </collision>
  </link>
  <link name="arm_flex_link">
    <inertial>
      <origin xyz="0.0025 0 0.1725" rpy="0 0 0"/>
      <mass value="1.34"/>
      <inertia ixx="0.0139695" ixy="0" ixz="0" iyy="0.0139695" iyz="0" izz="0.00135675"/>
    </inertial>
    <visual>
      <origin xyz="0.0025 0 0.1725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.345"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.0025 0 0.1725" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.345"/></geometry>
    </collision>
  </link>
  <link name="arm_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.000178646" ixy="0" ixz="0" iyy="0.000178646" iyz="0" izz="0.000253125"/>
    </inertial>
  </link>
  <link name="wrist_flex_link">
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.68"/>
      <inertia ixx="0.000139797" ixy="0" ixz="0" iyy="0.000139797" iyz="0" izz="9.826e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.017" length="0.04"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.017" length="0.04"/></geometry>
    </collision>
  </link>
  <link name="wrist_roll_link">
    <inertial>
      <origin xyz="-0.0075 0 0.094" rpy="0 0 0"/>
      <mass value="0.76"/>
      <inertia ixx="0.00119497" ixy="0" ixz="0" iyy="0.000931317" iyz="0" izz="0.00105418"/>
    </inertial>
    <visual>
      <origin xyz="-0.0075 0 0.094" rpy="0 0 0"/>
      <geometry><box size="0.079 0.102 0.092"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.0075 0 0.094" rpy="0 0 0"/>
      <geometry><box size="0.079 0.102 0.092"/></geometry>
    </collision>
  </link>
  <link name="hand_palm_link">
    <inertial>
      <origin xyz="0 0 -0.024" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="7.38e-05" ixy="0" ixz="0" iyy="4.5e-05" iyz="0" izz="6.12e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.024" rpy="0 0 0"/>
      <geometry><box size="0.036 0.06 0.048"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.024" rpy="0 0 0"/>
      <geometry><box size="0.036 0.06 0.048"/></geometry>
    </collision>
  </link>
  <link name="hand_motor_dummy_link"/>
  <link name="torso_lift_link">
    <inertial>
      <origin xyz="-0.038 0 -0.3165" rpy="0 0 0"/>
      <mass value="3.42"/>
      <inertia ixx="0.0932147" ixy="0" ixz="0" iyy="0.0945462" iyz="0" izz="0.0121866"/>
    </inertial>
    <visual>
      <origin xyz="-0.038 0 -0.3165" rpy="0 0 0"/>
      <geometry><box size="0.154 0.138 0.555"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.038 0 -0.3165" rpy="0 0 0"/>
      <geometry><box size="0.154 0.138 0.555"/></geometry>
    </collision>
  </link>
  <link name="head_pan_link"/>
  <link name="head_tilt_link">
    <inertial>
      <origin xyz="-0.053 0.001 0.112" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.0278325" ixy="0" ixz="0" iyy="0.0256077" iyz="0" izz="0.019161"/>
    </inertial>
    <visual>
      <origin xyz="-0.053 0.001 0.112" rpy="0 0 0"/>
      <geometry><box size="0.194 0.218 0.276"/></geometry>
    </visual>
    <collision>
      <origin xyz="-0.053 0.001 0.112" rpy="0 0 0"/>
      <geometry><box size="0.194 0.218 0.276"/></geometry>
    </collision>
  </link>
  <link name="head_rgbd_sensor_link"/>
  <joint name="base_x" type="prismatic">
    <parent link="world"/>
    <child link="base_x_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-100.0" upper="100.0" effort="1000.0" velocity="0.2"/>
  </joint>
  <joint name="base_y" type="prismatic">
    <parent link="base_x_link"/>
    <child link="base_y_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-100.0" upper="100.0" effort="1000.0" velocity="0.2"/>
  </joint>
  <joint name="base_yaw" type="continuous">
    <parent link="base_y_link"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000.0" velocity="1.0"/>
  </joint>
  <joint name="arm_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="arm_lift_link"/>
    <origin xyz="0 0 0.340" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.69" effort="100.0" velocity="0.2"/>
  </joint>
  <joint name="arm_flex_joint" type="revolute">
    <parent link="arm_lift_link"/>
    <child link="arm_flex_link"/>
    <origin xyz="0.141 0.078 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.62" upper="0.0" effort="100.0" velocity="1.2"/>
  </joint>
  <joint name="arm_roll_joint" type="revolute">
    <parent link="arm_flex_link"/>
    <child link="arm_roll_link"/>
    <origin xyz="0.005 0 0.345" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="3.84" effort="100.0" velocity="2.0"/>
  </joint>
  <joint name="wrist_flex_joint" type="revolute">
    <parent link="arm_roll_link"/>
    <child link="wrist_flex_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.92" upper="1.22" effort="100.0" velocity="1.5"/>
  </joint>
  <joint name="wrist_roll_joint" type="revolute">
    <parent link="wrist_flex_link"/>
    <child link="wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.92" upper="3.67" effort="100.0" velocity="1.5"/>
  </joint>
  <joint name="hand_palm_joint" type="fixed">
    <parent link="wrist_roll_link"/>
    <child link="hand_palm_link"/>
    <origin xyz="0.012 0 0.1405" rpy="0 0 3.141592653589793"/>
  </joint>
  <joint name="hand_motor_joint" type="revolute">
    <parent link="hand_palm_link"/>
    <child link="hand_motor_dummy_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.798" upper="1.24" effort="10.0" velocity="1.0"/>
  </joint>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="0 0 0.752" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.345" effort="100.0" velocity="0.1"/>
    <mimic joint="arm_lift_joint" multiplier="0.5" offset="0"/>
  </joint>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="head_pan_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.84" upper="1.75" effort="10.0" velocity="1.0"/>
  </joint>
  <joint name="head_tilt_joint" type="revolute">
    <parent link="head_pan_link"/>
    <child link="head_tilt_link"/>
    <origin xyz="0.02 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.57" upper="0.52" effort="10.0" velocity="1.0"/>
  </joint>
  <joint name="head_rgbd_sensor_joint" type="fixed">
    <parent link="head_tilt_link"/>
    <child link="head_rgbd_sensor_link"/>
    <origin xyz="-0.0798 0.022 0.2152" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
</robot>
