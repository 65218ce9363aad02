<?xml version="1.0"?>
<!-- Kinova Gen3 7-DoF arm with a Robotiq-2F-85-like parallel gripper, ONE arm.
     Written for FabricFold from Kinova's published kinematic numbers (the kortex_description URDF in
     Kinovarobotics/ros_kortex, and the Gen3 user guide): joint origins/limits are Kinova's, collision shapes are
     primitive cylinders/boxes sized to enclose each link, inertias are those of the primitive with the
     published link mass (approximate: good enough for a position-controlled simulation).
     Continuous joints (1, 3, 5, 7) are modelled as revolute with +-2pi limits so that Pinocchio
     gives nq = nv = 7 and Ruckig/pybullet see plain angles.
     Gripper: fingers are two prismatic joints, 0 = open (86 mm between pads), 0.042 = closed
     (each pad moves 42 mm toward the centre along tool_frame x). tool_frame is the pinch point,
     0.120 m along end_effector_link z; the pad tips extend 5 mm beyond it. -->
<robot name="gen3_robotiq">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.0855" rpy="0 0 0"/>
      <mass value="1.697"/>
      <inertia ixx="0.00503288" ixy="0" ixz="0" iyy="0.00503288" iyz="0" izz="0.00179543"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0855" rpy="0 0 0"/>
      <geometry><cylinder radius="0.046" length="0.171"/></geometry>
      <material name="base_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.0855" rpy="0 0 0"/>
      <geometry><cylinder radius="0.046" length="0.171"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.15643" rpy="3.14159265359 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="1.3963" effort="39"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 -0.087" rpy="0 0 0"/>
      <mass value="1.377"/>
      <inertia ixx="0.0042026" ixy="0" ixz="0" iyy="0.0042026" iyz="0" izz="0.00145687"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.087" rpy="0 0 0"/>
      <geometry><cylinder radius="0.046" length="0.174"/></geometry>
      <material name="shoulder_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.087" rpy="0 0 0"/>
      <geometry><cylinder radius="0.046" length="0.174"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="shoulder_link"/>
    <child link="half_arm_1_link"/>
    <origin xyz="0 0.005375 -0.12838" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.24" upper="2.24" velocity="1.3963" effort="39"/>
  </joint>
  <link name="half_arm_1_link">
    <inertial>
      <origin xyz="0 -0.0895 0" rpy="1.57079632679 0 0"/>
      <mass value="1.164"/>
      <inertia ixx="0.00773953" ixy="0" ixz="0" iyy="0.00773953" iyz="0" izz="0.00123151"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0895 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.046" length="0.271"/></geometry>
      <material name="half_arm_1_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 -0.0895 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.046" length="0.271"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="half_arm_1_link"/>
    <child link="half_arm_2_link"/>
    <origin xyz="0 -0.21038 -0.006375" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="1.3963" effort="39"/>
  </joint>
  <link name="half_arm_2_link">
    <inertial>
      <origin xyz="0 0 -0.128" rpy="0 0 0"/>
      <mass value="1.164"/>
      <inertia ixx="0.00697275" ixy="0" ixz="0" iyy="0.00697275" iyz="0" izz="0.00123151"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.128" rpy="0 0 0"/>
      <geometry><cylinder radius="0.046" length="0.256"/></geometry>
      <material name="half_arm_2_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.128" rpy="0 0 0"/>
      <geometry><cylinder radius="0.046" length="0.256"/></geometry>
    </collision>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="half_arm_2_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 0.006375 -0.21038" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.57" upper="2.57" velocity="1.3963" effort="39"/>
  </joint>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 -0.0875 0" rpy="1.57079632679 0 0"/>
      <mass value="0.93"/>
      <inertia ixx="0.00601687" ixy="0" ixz="0" iyy="0.00601687" iyz="0" izz="0.00098394"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0875 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.046" length="0.267"/></geometry>
      <material name="forearm_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 -0.0875 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.046" length="0.267"/></geometry>
    </collision>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="forearm_link"/>
    <child link="spherical_wrist_1_link"/>
    <origin xyz="0 -0.20843 -0.006375" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="1.2218" effort="9"/>
  </joint>
  <link name="spherical_wrist_1_link">
    <inertial>
      <origin xyz="0 0 -0.0705" rpy="0 0 0"/>
      <mass value="0.678"/>
      <inertia ixx="0.00133091" ixy="0" ixz="0" iyy="0.00133091" iyz="0" izz="0.000415275"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0705" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.141"/></geometry>
      <material name="spherical_wrist_1_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0705" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.141"/></geometry>
    </collision>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="spherical_wrist_1_link"/>
    <child link="spherical_wrist_2_link"/>
    <origin xyz="0 0.00017505 -0.10593" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="2.09" velocity="1.2218" effort="9"/>
  </joint>
  <link name="spherical_wrist_2_link">
    <inertial>
      <origin xyz="0 -0.0415 0" rpy="1.57079632679 0 0"/>
      <mass value="0.678"/>
      <inertia ixx="0.00153025" ixy="0" ixz="0" iyy="0.00153025" iyz="0" izz="0.000415275"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0415 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.035" length="0.153"/></geometry>
      <material name="spherical_wrist_2_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 -0.0415 0" rpy="1.57079632679 0 0"/>
      <geometry><cylinder radius="0.035" length="0.153"/></geometry>
    </collision>
  </link>
  <joint name="joint_7" type="revolute">
    <parent link="spherical_wrist_2_link"/>
    <child link="bracelet_link"/>
    <origin xyz="0 -0.10593 -0.00017505" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" velocity="1.2218" effort="9"/>
  </joint>
  <link name="bracelet_link">
    <inertial>
      <origin xyz="0 0 -0.032" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000351167" ixy="0" ixz="0" iyy="0.000351167" iyz="0" izz="0.000361"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.032" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.064"/></geometry>
      <material name="bracelet_link_mat"><color rgba="0.7 0.7 0.75 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.032" rpy="0 0 0"/>
      <geometry><cylinder radius="0.038" length="0.064"/></geometry>
    </collision>
  </link>
  <link name="end_effector_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <joint name="end_effector" type="fixed">
    <parent link="bracelet_link"/>
    <child link="end_effector_link"/>
    <origin xyz="0 0 -0.061525" rpy="3.14159265359 0 0"/>
  </joint>
  <link name="gripper_base_link">
    <inertial>
      <origin xyz="0 0 0.0425" rpy="0 0 0"/>
      <mass value="0.23"/>
      <inertia ixx="0.000246292" ixy="0" ixz="0" iyy="0.000276958" iyz="0" izz="0.000246292"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0425" rpy="0 0 0"/>
      <geometry><box size="0.085 0.075 0.085"/></geometry>
      <material name="gripper_base_link_mat"><color rgba="0.2 0.2 0.2 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.0425" rpy="0 0 0"/>
      <geometry><box size="0.085 0.075 0.085"/></geometry>
    </collision>
  </link>
  <joint name="gripper_mount" type="fixed">
    <parent link="end_effector_link"/>
    <child link="gripper_base_link"/>
    <origin xyz="0 0 0" rpy="0 0 1.57079632679"/>
  </joint>
  <link name="left_finger_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="3.15042e-06" ixy="0" ixz="0" iyy="2.41095e-06" iyz="0" izz="8.73871e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.00635 0.022 0.0375"/></geometry>
      <material name="left_finger_link_mat"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.00635 0.022 0.0375"/></geometry>
    </collision>
  </link>
  <joint name="left_finger_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="left_finger_link"/>
    <origin xyz="0.046175 0 0.10625" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0.0" upper="0.042" velocity="0.15" effort="100"/>
  </joint>
  <link name="right_finger_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="3.15042e-06" ixy="0" ixz="0" iyy="2.41095e-06" iyz="0" izz="8.73871e-07"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.00635 0.022 0.0375"/></geometry>
      <material name="right_finger_link_mat"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.00635 0.022 0.0375"/></geometry>
    </collision>
  </link>
  <joint name="right_finger_joint" type="prismatic">
    <parent link="gripper_base_link"/>
    <child link="right_finger_link"/>
    <origin xyz="-0.046175 0 0.10625" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="0.042" velocity="0.15" effort="100"/>
  </joint>
  <link name="tool_frame">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/>
    </inertial>
  </link>
  <joint name="tool_frame_joint" type="fixed">
    <parent link="gripper_base_link"/>
    <child link="tool_frame"/>
    <origin xyz="0 0 0.120" rpy="0 0 0"/>
  </joint>
</robot>
