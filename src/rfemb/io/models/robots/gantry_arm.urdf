<?xml version="1.0"?>
<!--
  gantry_arm: a floor track (7th axis) carrying a three-axis arm, sized to carry a
  1 m elastic rod (about 2.5 kg) clamped at the tool flange. Written for rfemb.

  Kinematic chain (4 DOF):
    base_link  -track_x (prismatic, +x)->  carriage  -riser_mount (fixed)->  riser
               -shoulder_yaw (revolute)->  turret  -shoulder_pitch (revolute)->  upper_arm
               -elbow (revolute)->  forearm  -flange_mount (fixed)->  flange
               -tool0_mount (fixed)->  tool0

  Pose at q = 0: the shoulder is 1.23 m above the floor at x = 0.3 m, the upper arm points
  along +x (0.6 m), the forearm hangs straight down (0.5 m). The arm's links use the
  usual "x along the link, z along the joint axis" convention, so the joint frames carry
  rpy rotations; the riser is bolted to the carriage turned by 45 degrees about z.
  tool0 follows the ROS-Industrial convention: z points out of the flange (down at
  q = 0), x along world +y, y along world +x.

  Masses and inertias are those of simple solids (boxes, tubes, a disk) about their own
  centres of mass; every tensor is positive definite and satisfies the triangle
  inequality. Damping (<dynamics damping>) is viscous joint friction: N*s/m for the track,
  N*m*s/rad for the revolute joints. Limits are nominal.
-->
<robot name="gantry_arm">

  <!-- Floor track: steel box beam 3.0 x 0.30 x 0.15 m, 90 kg (fixed to the ground). -->
  <link name="base_link">
    <inertial>
      <origin xyz="1.5 0 0.075" rpy="0 0 0"/>
      <mass value="90.0"/>
      <inertia ixx="0.84375" ixy="0" ixz="0" iyy="67.66875" iyz="0" izz="68.175"/>
    </inertial>
  </link>

  <!-- Carriage: plate 0.50 x 0.40 x 0.08 m, 28 kg, sliding on top of the track. -->
  <joint name="track_x" type="prismatic">
    <parent link="base_link"/>
    <child link="carriage"/>
    <origin xyz="0.3 0 0.15" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="2.4" effort="1500" velocity="1.0"/>
    <dynamics damping="40.0"/>
  </joint>

  <link name="carriage">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="28.0"/>
      <inertia ixx="0.38826666666666665" ixy="0" ixz="0" iyy="0.5982666666666667" iyz="0"
               izz="0.9566666666666667"/>
    </inertial>
  </link>

  <!-- Riser: box 0.25 x 0.18 x 0.80 m, 22 kg, bolted to the carriage turned by 45 deg;
       its cable duct puts the centre of mass 1 cm off the column's axis. -->
  <joint name="riser_mount" type="fixed">
    <parent link="carriage"/>
    <child link="riser"/>
    <origin xyz="0 0 0.08" rpy="0 0 0.7853981633974483"/>
  </joint>

  <link name="riser">
    <inertial>
      <origin xyz="0.01 0 0.4" rpy="0 0 0"/>
      <mass value="22.0"/>
      <inertia ixx="1.2327333333333332" ixy="0" ixz="0" iyy="1.2879166666666666" iyz="0"
               izz="0.17398333333333332"/>
    </inertial>
  </link>

  <!-- Turret: cylinder r = 0.12 m, h = 0.20 m, 10 kg; the motor shifts its centre of
       mass 2 cm forward. The joint frame turns back by -45 deg, so the turret frame is
       parallel to the track at q = 0. -->
  <joint name="shoulder_yaw" type="revolute">
    <parent link="riser"/>
    <child link="turret"/>
    <origin xyz="0 0 0.8" rpy="0 0 -0.7853981633974483"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="300" velocity="2.0"/>
    <dynamics damping="2.5"/>
  </joint>

  <link name="turret">
    <inertial>
      <origin xyz="0.02 0 0.1" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="0.06933333333333333" ixy="0" ixz="0" iyy="0.06933333333333333" iyz="0"
               izz="0.072"/>
    </inertial>
  </link>

  <!-- Upper arm: aluminium tube 0.6 m, r = 50/40 mm, 7.5 kg. The joint frame's roll of
       90 deg makes its z (the axis) horizontal (world -y) and its y point up; positive
       angles lift the arm. -->
  <joint name="shoulder_pitch" type="revolute">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5" upper="1.5" effort="400" velocity="1.5"/>
    <dynamics damping="2.5"/>
  </joint>

  <!-- The tensor is written about the tube's own axis (inertial z) as CAD tools export
       it; the inertial frame's pitch of 90 deg turns that axis onto the link's x. -->
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <mass value="7.5"/>
      <inertia ixx="0.2326875" ixy="0" ixz="0" iyy="0.2326875" iyz="0" izz="0.015375"/>
    </inertial>
  </link>

  <!-- Forearm: tube 0.5 m, r = 40/32 mm, 4.5 kg, hanging down at q = 0 (joint frame yawed
       by -90 deg about the elbow axis). -->
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.6 0 0" rpy="0 0 -1.5707963267948966"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="200" velocity="2.0"/>
    <dynamics damping="1.5"/>
  </joint>

  <link name="forearm">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0.005904" ixy="0" ixz="0" iyy="0.096702" iyz="0" izz="0.096702"/>
    </inertial>
  </link>

  <!-- Flange and clamp: steel disk r = 0.06 m, 0.04 m thick, 1.2 kg, at the forearm's end. -->
  <joint name="flange_mount" type="fixed">
    <parent link="forearm"/>
    <child link="flange"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
  </joint>

  <link name="flange">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.00216" ixy="0" ixz="0" iyy="0.00124" iyz="0" izz="0.00124"/>
    </inertial>
  </link>

  <!-- Tool frame on the flange face, massless; z out of the flange. -->
  <joint name="tool0_mount" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0.04 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>

  <link name="tool0"/>

</robot>
