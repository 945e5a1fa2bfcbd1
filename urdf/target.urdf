<?xml version="1.0"?>
<!--
  The visual-servoing target (SPEC 8, robot experiments): a white plate carrying four
  black discs, for the simulated eye-in-hand camera.

  Frame o is this base link's frame.
  Plate: a white box 0.7 x 0.7 x 0.005 m whose top face is the target plane z = 0
    (box centre at z = -0.0025 m).
  Discs: radius 0.01 m, flat and two-sided (target_disc.obj: a 128-gon of circumradius 1
    scaled by the radius), centred at (0.25, 0.25, 0.0002), (-0.25, 0.25, 0.0002),
    (-0.25, -0.25, 0.0002) and (0.25, -0.25, 0.0002) m: the corners of a square of
    side 0.5 m centred on the origin, 0.2 mm above the plate (no z-fighting).
  Its size: the robot experiments view it from 1.0 m (docs/paper-notes.md, "Robot
    experiments"), where it makes the image a 0.25 m square made at 0.5 m.
  A mesh, not a cylinder primitive: pybullet renders primitive cylinders as a convex hull
  grown by a 1 mm margin. replicate/rendering/__init__.py holds the same numbers
  (tests/test_rendering.py checks them).
-->
<robot name="target">
  <material name="white">
    <color rgba="1 1 1 1"/>
  </material>
  <material name="black">
    <color rgba="0 0 0 1"/>
  </material>
  <link name="target">
    <inertial>  <!-- static: the target is loaded with a fixed base -->
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <geometry>
        <box size="0.7 0.7 0.005"/>
      </geometry>
      <material name="white"/>
    </visual>
    <visual>
      <origin xyz="0.25 0.25 0.0002" rpy="0 0 0"/>
      <geometry>
        <mesh filename="target_disc.obj" scale="0.01 0.01 1"/>
      </geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="-0.25 0.25 0.0002" rpy="0 0 0"/>
      <geometry>
        <mesh filename="target_disc.obj" scale="0.01 0.01 1"/>
      </geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="-0.25 -0.25 0.0002" rpy="0 0 0"/>
      <geometry>
        <mesh filename="target_disc.obj" scale="0.01 0.01 1"/>
      </geometry>
      <material name="black"/>
    </visual>
    <visual>
      <origin xyz="0.25 -0.25 0.0002" rpy="0 0 0"/>
      <geometry>
        <mesh filename="target_disc.obj" scale="0.01 0.01 1"/>
      </geometry>
      <material name="black"/>
    </visual>
  </link>
</robot>
