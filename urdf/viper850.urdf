<?xml version="1.0"?>
<!--
  Adept Viper 850, 6-DOF arm, with the kinematics of ViSP's vpViper850 (classic DH).
  T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), fMe = T1 T2 T3 T4 T5 T6 Tz(0.1816):
    i   a_i (m)  d_i (m)  alpha_i  theta_i
    1   0.075    0.335    -pi/2    q1
    2   0.365    0        0        q2
    3   0.090    0        -pi/2    q3 - pi
    4   0        0.405    pi/2     q4
    5   0        0        -pi/2    q5
    6   0        0        0        q6 - pi
  The URDF frame of link i is DH frame i-1 turned by theta_i about its z (the axis of
  joint i), so every URDF joint angle equals q_i; joint i's fixed origin is
  Tz(d_{i-1}) Tx(a_{i-1}) Rx(alpha_{i-1}) Rz(offset_i). Shapes are grey primitives; each
  link's inertial frame is the centre of its primitive, its inertia that of the
  primitive (solid box: m (b^2 + c^2) / 12; solid cylinder: m (3 r^2 + h^2) / 12,
  m r^2 / 2 about its axis). Total mass 30 kg. Velocity limits after Adept's data
  sheet (250, 250, 250, 375, 375, 600 deg/s); efforts are plausible, in N m.
  replicate/platforms/kinematics.py holds the same table; tests/test_kinematics.py checks
  that pybullet and yourdfpy read this file to the same fMe(q).
-->
<robot name="viper850">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="dark_grey"><color rgba="0.25 0.25 0.25 1"/></material>

  <!-- base frame f (DH frame 0), on the floor plate; joint 1 axis is its z -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="9"/>
      <inertia ixx="0.057225" ixy="0" ixz="0" iyy="0.057225" iyz="0" izz="0.05445"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.2"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.2"/></geometry>
    </collision>
  </link>

  <!-- DH frame 0 turned by q1 about z; shoulder housing up to the joint 2 axis -->
  <link name="link1">
    <inertial>
      <origin xyz="0.04 0 0.3175" rpy="0 0 0"/>
      <mass value="7"/>
      <inertia ixx="0.0511146" ixy="0" ixz="0" iyy="0.0686729" iyz="0" izz="0.0553583"/>
    </inertial>
    <visual>
      <origin xyz="0.04 0 0.3175" rpy="0 0 0"/>
      <geometry><box size="0.25 0.18 0.235"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.04 0 0.3175" rpy="0 0 0"/>
      <geometry><box size="0.25 0.18 0.235"/></geometry>
    </collision>
  </link>

  <!-- DH frame 1 turned by q2; upper arm along x, a2 = 0.365 m -->
  <link name="link2">
    <inertial>
      <origin xyz="0.1825 0 0" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0.0122" ixy="0" ixz="0" iyy="0.122612" iyz="0" izz="0.124812"/>
    </inertial>
    <visual>
      <origin xyz="0.1825 0 0" rpy="0 0 0"/>
      <geometry><box size="0.485 0.12 0.1"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.1825 0 0" rpy="0 0 0"/>
      <geometry><box size="0.485 0.12 0.1"/></geometry>
    </collision>
  </link>

  <!-- DH frame 2 turned by q3 - pi; elbow, a3 = 0.090 m, forearm axis along y -->
  <link name="link3">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.0116667" ixy="0" ixz="0" iyy="0.0158667" iyz="0" izz="0.0191333"/>
    </inertial>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.2 0.16 0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.2 0.16 0.12"/></geometry>
    </collision>
  </link>

  <!-- DH frame 3 turned by q4; forearm along z, d4 = 0.405 m -->
  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.22" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.018224" ixy="0" ixz="0" iyy="0.018224" iyz="0" izz="0.00378125"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.22" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.28"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.22" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.28"/></geometry>
    </collision>
  </link>

  <!-- DH frame 4 turned by q5; wrist centre -->
  <link name="link5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00196" ixy="0" ixz="0" iyy="0.00196" iyz="0" izz="0.0015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.11"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.11"/></geometry>
    </collision>
  </link>

  <!-- DH frame 5 turned by q6 - pi (= DH frame 6); flange and tool up to d6 = 0.1816 m -->
  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.1158" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000874732" ixy="0" ixz="0" iyy="0.000874732" iyz="0" izz="0.00030625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1158" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.1316"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1158" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.1316"/></geometry>
    </collision>
  </link>

  <!-- end-effector frame e: DH frame 6 moved by d6 = 0.1816 m along z; camera mount plate -->
  <link name="ee">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="5.16667e-05" ixy="0" ixz="0" iyy="5.16667e-05" iyz="0" izz="9e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
    </collision>
  </link>

  <!-- camera frame c: x right, y down, z along the optical axis (OpenCV); body behind c -->
  <link name="camera">
    <inertial>
      <origin xyz="0 0 -0.0225" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.35417e-05" ixy="0" ixz="0" iyy="3.10417e-05" iyz="0" izz="3.41667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0225" rpy="0 0 0"/>
      <geometry><box size="0.05 0.04 0.035"/></geometry>
      <material name="dark_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0225" rpy="0 0 0"/>
      <geometry><box size="0.05 0.04 0.035"/></geometry>
    </collision>
  </link>

  <!-- q1 about z of DH frame 0 -->
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96705972839036" upper="2.96705972839036" velocity="4.36332312998582" effort="150"/>
  </joint>

  <!-- Tz(d1 = 0.335) Tx(a1 = 0.075) Rx(-pi/2); q2 -->
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.075 0 0.335" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.31612557878923" upper="0.785398163397448" velocity="4.36332312998582" effort="150"/>
  </joint>

  <!-- Tx(a2 = 0.365) Rz(-pi): the offset of theta3 = q3 - pi -->
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.365 0 0" rpy="0 0 -3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.506145483078356" upper="4.46804288510548" velocity="4.36332312998582" effort="80"/>
  </joint>

  <!-- Tx(a3 = 0.090) Rx(-pi/2); q4 -->
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.09 0 0" rpy="-1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.31612557878923" upper="3.31612557878923" velocity="6.54498469497874" effort="30"/>
  </joint>

  <!-- Tz(d4 = 0.405) Rx(pi/2); q5 -->
  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.405" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023932" upper="2.0943951023932" velocity="6.54498469497874" effort="30"/>
  </joint>

  <!-- Rx(-pi/2) Rz(-pi) = rpy (pi/2, 0, pi): the offset of theta6 = q6 - pi -->
  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267949 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.28318530717959" upper="6.28318530717959" velocity="10.471975511966" effort="15"/>
  </joint>

  <!-- Tz(d6 = 0.1816) -->
  <joint name="ee_joint" type="fixed">
    <parent link="link6"/>
    <child link="ee"/>
    <origin xyz="0 0 0.1816" rpy="0 0 0"/>
  </joint>

  <!-- hand-eye transform eMc: translation (0, 0, 0.06) m, no rotation -->
  <joint name="camera_joint" type="fixed">
    <parent link="ee"/>
    <child link="camera"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
  </joint>
</robot>
