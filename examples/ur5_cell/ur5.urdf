<?xml version="1.0" encoding="utf-8"?>
<!--
  A UR5 arm with a two-finger gripper, collision geometry as primitive shapes only (no meshes, no visuals).
  This project's own file (voxcegar, MIT licence like the repository).

  Kinematics: the UR5's published parameters (Universal Robots' DH table: d1 = 0.089159, a2 = -0.425,
  a3 = -0.39225, d4 = 0.10915, d5 = 0.09465, d6 = 0.0823), laid out with the joint origins, axes and limits
  of the ros-industrial ur_description UR5 (the same decimals, so both give the same poses to 1e-12).
  Collision shapes: cylinders and boxes sized to contain that package's collision meshes of each link
  (measured with trimesh; see README.md beside this file). The gripper is made up: a palm and two fingers.
  Units: metres and radians.
-->
<robot name="ur5">
  <link name="base_link">
    <collision><origin xyz="0 0 0.009"/><geometry><cylinder radius="0.076" length="0.026"/></geometry></collision>
    <!-- the cable connector -->
    <collision><origin xyz="0 -0.091 0.0055"/><geometry><box size="0.036 0.042 0.02"/></geometry></collision>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.089159" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" effort="150" velocity="3.15"/>
  </joint>
  <link name="shoulder_link">
    <!-- the base joint's housing (vertical), and the shoulder joint's (along y) -->
    <collision><origin xyz="0 0 0.0015"/><geometry><cylinder radius="0.06" length="0.136"/></geometry></collision>
    <collision><origin xyz="0 0.036 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.072"/></geometry></collision>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0.13585 0" rpy="0 1.57079632679 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28318530718" upper="6.28318530718" effort="150" velocity="3.15"/>
  </joint>
  <link name="upper_arm_link">
    <!-- shoulder end (along y), the tube (along z), elbow end (along y) -->
    <collision><origin xyz="0 0.002 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.061" length="0.138"/></geometry></collision>
    <collision><origin xyz="0 0 0.2125"/><geometry><cylinder radius="0.06" length="0.38"/></geometry></collision>
    <collision><origin xyz="0 0.002 0.425" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.061" length="0.138"/></geometry></collision>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="0 -0.1197 0.425" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159265359" upper="3.14159265359" effort="150" velocity="3.15"/>
  </joint>
  <link name="forearm_link">
    <collision><origin xyz="0 0.009 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry></collision>
    <collision><origin xyz="0 0 0.195"/><geometry><cylinder radius="0.05" length="0.31"/></geometry></collision>
    <collision><origin xyz="0 -0.005 0.39225" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.108"/></geometry></collision>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="0 0 0.39225" rpy="0 1.57079632679 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28318530718" upper="6.28318530718" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_1_link">
    <!-- around the wrist 1 axis (y), then around the wrist 2 axis (z) -->
    <collision><origin xyz="0 0.07 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.047"/></geometry></collision>
    <collision><origin xyz="0 0.093 -0.005"/><geometry><cylinder radius="0.045" length="0.108"/></geometry></collision>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 0.093 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530718" upper="6.28318530718" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_2_link">
    <!-- around the wrist 2 axis (z), then around the wrist 3 axis (y) -->
    <collision><origin xyz="0 0 0.071"/><geometry><cylinder radius="0.045" length="0.047"/></geometry></collision>
    <collision><origin xyz="0 -0.005 0.09465" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.108"/></geometry></collision>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.28318530718" upper="6.28318530718" effort="28" velocity="3.2"/>
  </joint>
  <link name="wrist_3_link">
    <!-- the tool flange -->
    <collision><origin xyz="0 0.0645 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.037"/></geometry></collision>
  </link>

  <joint name="ee_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="ee_link"/>
    <origin xyz="0 0.0823 0" rpy="0 0 1.57079632679"/>
  </joint>
  <link name="ee_link"/>

  <!-- the flange frame of the UR controller (z out of the flange) -->
  <joint name="wrist_3_link-tool0_fixed_joint" type="fixed">
    <parent link="wrist_3_link"/><child link="tool0"/>
    <origin xyz="0 0.0823 0" rpy="-1.57079632679 0 0"/>
  </joint>
  <link name="tool0"/>

  <!-- the UR controller's base frame (base_link turned half a turn about z) -->
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/><child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 -3.14159265359"/>
  </joint>
  <link name="base"/>

  <!-- a simple two-finger gripper on the flange: palm 80 x 80 x 20 mm, fingers 10 x 20 x 60 mm, 60 mm apart -->
  <joint name="gripper_joint" type="fixed">
    <parent link="tool0"/><child link="gripper_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="gripper_link">
    <collision><origin xyz="0 0 0.01"/><geometry><box size="0.08 0.08 0.02"/></geometry></collision>
    <collision><origin xyz="0.03 0 0.05"/><geometry><box size="0.01 0.02 0.06"/></geometry></collision>
    <collision><origin xyz="-0.03 0 0.05"/><geometry><box size="0.01 0.02 0.06"/></geometry></collision>
  </link>
</robot>
