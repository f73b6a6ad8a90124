<?xml version="1.0"?>
<!-- RRRTT planar macro-micro robot of Freeman (2012), section 2.1 and chapter 4.
     Macro: two revolute links of length 1 about z. Micro: a revolute joint about z at the
     end of link 2, then two prismatic joints along the tool's x and y axes.
     Forward kinematics: eqs 2.1.1-2.1.3; Jacobian in tool coordinates: eq. 2.1.6.
     Prismatic limits are wide (+-3 m) so the unconstrained run of section 4.3, which moves
     the micro joints over the whole path, stays inside them; the joint-limit penalty of
     section 4.4 is configured separately (configs/). -->
<robot name="rrrtt">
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
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.167267" iyz="0" izz="0.167267"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1 0.06 0.06"/></geometry>
      <material name="macro_blue"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.048" length="0.084"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.167267" iyz="0" izz="0.167267"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <geometry><box size="1 0.06 0.06"/></geometry>
      <material name="macro_blue"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.048" length="0.084"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.025 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.000125" ixy="0" ixz="0" iyy="0.000125" iyz="0" izz="0.000125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
      <material name="micro_orange"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="5.33333e-05" ixy="0" ixz="0" iyy="5.33333e-05" iyz="0" izz="5.33333e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.04"/></geometry>
      <material name="micro_orange"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.032" length="0.056"/></geometry>
      <material name="joint_grey"/>
    </visual>
  </link>
  <link name="link5">
    <inertial>
      <origin xyz="0.015 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.5e-05" ixy="0" ixz="0" iyy="1.5e-05" iyz="0" izz="1.5e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.03"/></geometry>
      <material name="micro_orange"/>
    </visual>
    <visual>
      <geometry><cylinder radius="0.024" length="0.042"/></geometry>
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
    <limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="2"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="100" velocity="2"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="1 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307" upper="6.283185307" effort="20" velocity="10"/>
  </joint>
  <joint name="joint4" type="prismatic">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="20" velocity="5"/>
  </joint>
  <joint name="joint5" type="prismatic">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="20" velocity="5"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="link5"/>
    <child link="tool"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
