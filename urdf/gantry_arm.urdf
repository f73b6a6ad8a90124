<?xml version="1.0"?>
<!-- A six-joint arm with the kinematics of a UR5 (Universal Robots published joint
     placements) hanging from a three-axis gantry (x, y, z prismatic): nine joints for a
     pose task (m = 6, r = 3), the macro-micro cell of Freeman (2012) Fig. 1.2 in SE(3).
     Not a thesis robot: it is here to test mjplan on a robot nobody tuned it for. The arm
     hangs with its base z axis pointing down. Stage strokes and speeds are those of a
     small gantry; the arm joints keep +-2 pi (wrists) and +-pi (shoulder and elbow). -->
<robot name="gantry_arm">
  <material name="grey"><color rgba="0.35 0.35 0.35 1"/></material>
  <material name="blue"><color rgba="0.20 0.40 0.80 1"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.15 1"/></material>
  <material name="green"><color rgba="0.25 0.65 0.35 1"/></material>
  <material name="red"><color rgba="0.85 0.10 0.10 1"/></material>
  <link name="world">
  </link>
  <link name="stage_x">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="20"/>
      <inertia ixx="0.009" ixy="0" ixz="0" iyy="0.1545" iyz="0" izz="0.1545"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.08"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="stage_y">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="12"/>
      <inertia ixx="0.0054" ixy="0" ixz="0" iyy="0.0652" iyz="0" izz="0.0652"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.2 0.25 0.08"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <link name="stage_z">
    <inertial>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.0036" ixy="0" ixz="0" iyy="0.168467" iyz="0" izz="0.168467"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.5"/></geometry>
      <material name="green"/>
    </visual>
  </link>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.00423333" iyz="0" izz="0.00423333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.05"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.7"/>
      <inertia ixx="0.001665" ixy="0" ixz="0" iyy="0.00777" iyz="0" izz="0.00777"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <mass value="8.4"/>
      <inertia ixx="0.00378" ixy="0" ixz="0" iyy="0.128328" iyz="0" izz="0.128328"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.425"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="forearm_link">
    <inertial>
      <origin xyz="0 0 0.196" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="0.001035" ixy="0" ixz="0" iyy="0.0299698" iyz="0" izz="0.0299698"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.196" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.392"/></geometry>
      <material name="blue"/>
    </visual>
  </link>
  <link name="wrist_1_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00054" ixy="0" ixz="0" iyy="0.00171" iyz="0" izz="0.00171"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="wrist_2_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00054" ixy="0" ixz="0" iyy="0.00171" iyz="0" izz="0.00171"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="wrist_3_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.19"/>
      <inertia ixx="8.55e-05" ixy="0" ixz="0" iyy="6.80833e-05" iyz="0" izz="6.80833e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <link name="tool">
    <visual>
      <geometry><sphere radius="0.02"/></geometry>
      <material name="red"/>
    </visual>
  </link>
  <joint name="stage_x_joint" type="prismatic">
    <parent link="world"/>
    <child link="stage_x"/>
    <origin xyz="0 0 1.5" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.2" effort="500" velocity="0.5"/>
  </joint>
  <joint name="stage_y_joint" type="prismatic">
    <parent link="stage_x"/>
    <child link="stage_y"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.4" upper="0.4" effort="500" velocity="0.5"/>
  </joint>
  <joint name="stage_z_joint" type="prismatic">
    <parent link="stage_y"/>
    <child link="stage_z"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.3" effort="500" velocity="0.3"/>
  </joint>
  <joint name="arm_mount" type="fixed">
    <parent link="stage_z"/>
    <child link="base_link"/>
    <origin xyz="0 0 -0.05" rpy="3.14159265 0 0"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.15"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.57079633 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.15"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265" upper="3.14159265" effort="150" velocity="3.15"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.57079633 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="28" velocity="3.2"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="28" velocity="3.2"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28318531" upper="6.28318531" effort="28" velocity="3.2"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="tool"/>
    <origin xyz="0 0.0823 0" rpy="0 0 1.57079633"/>
  </joint>
</robot>
