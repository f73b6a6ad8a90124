<?xml version="1.0"?>
<!-- RRRRR planar macro-micro robot of Freeman (2012), chapter 5.
     Macro: two revolute links of length 2 about z. Micro: two revolute links of length 0.2
     and a last revolute axis of zero length that sets the tool orientation.
     Jacobian in tool coordinates: eq. 5.0.1. -->
<robot name="rrrrr">
  <material name="macro_blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="micro_orange"><color rgba="0.95 0.55 0.15 1"/></material>
  <material name="joint_grey"><color rgba="0.35 0.35 0.35 1"/></material>
  <material name="tool_red"><color rgba="0.85 0.10 0.10 1"/></material>
  <link name="base_link">
    <visual>
      <geometry><cylinder radius="0.12" length="0.05"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.00426667" ixy="0" ixz="0" iyy="1.33547" iyz="0" izz="1.33547"/>
    </inertial>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><box size="2 0.08 0.08"/></geometry>
      <material name="macro_blue"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.064" length="0.112"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.00426667" ixy="0" ixz="0" iyy="1.33547" iyz="0" izz="1.33547"/>
    </inertial>
    <visual>
      <origin xyz="1 0 0" rpy="0 0 0"/>
      <geometry><box size="2 0.08 0.08"/></geometry>
      <material name="macro_blue"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.064" length="0.112"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="3e-05" ixy="0" ixz="0" iyy="0.000681667" iyz="0" izz="0.000681667"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <geometry><box size="0.2 0.03 0.03"/></geometry>
      <material name="micro_orange"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.024" length="0.042"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="3e-05" ixy="0" ixz="0" iyy="0.000681667" iyz="0" izz="0.000681667"/>
    </inertial>
    <visual>
      <origin xyz="0.1 0 0" rpy="0 0 0"/>
      <geometry><box size="0.2 0.03 0.03"/></geometry>
      <material name="micro_orange"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.024" length="0.042"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0.01 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="3.33333e-06" ixy="0" ixz="0" iyy="3.33333e-06" iyz="0" izz="3.33333e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 0.02"/></geometry>
      <material name="micro_orange"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.016" length="0.028"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="tool">
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="tool_red"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="200" velocity="2"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="2 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="200" velocity="2"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="2 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="10" velocity="10"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="10" velocity="10"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="10" velocity="10"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link5"/>
    <child link="tool"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
