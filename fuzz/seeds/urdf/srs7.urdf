<?xml version="1.0"?>
<!--
  srs7: a 7-DoF S-R-S arm after the paper's test robot (one arm of the LSR TU München
  dual-arm robot, paper §4 and Fig. 4).

  Taken from the paper:
    - 7 DoF: a 3-DoF spherical shoulder (three revolute joints with intersecting axes), a
      revolute elbow, a 3-DoF spherical wrist;
    - about 13.5 kg for the arm (here 13.5 kg: 13.0 kg of links, 0.25 kg sensor, 0.25 kg tool);
    - 6 kg payload, 0.86 m maximum reach (here shoulder centre to flange: 0.40 + 0.39 + 0.07 m);
    - DC motors with harmonic drives, a six-axis F/T sensor (JR3) at the end effector.
  Chosen here (the paper gives no dimensions):
    - axis sequence z-y-z (shoulder), y (elbow), z-y-z (wrist), all links straight up at q = 0;
    - shoulder 0.30 m above the base, upper arm 0.40 m, forearm 0.39 m, wrist to flange 0.07 m;
    - link masses and solid-cylinder inertias (positive definite, triangle inequality holds);
    - limits: ±170° (axial joints), ±120° (pitch joints), ±175° (flange); efforts 150 / 150 /
      80 / 80 / 40 / 40 / 20 N·m (enough for the 6 kg payload at full reach with margin);
      velocities 1.7 to 3.0 rad/s, typical of harmonic-drive joints;
    - a 35 mm F/T sensor on the flange (frame `ft_sensor`, z out of the flange), a 100 mm tool
      with a 10 mm radius ball tip (frame `tool_tip` at the ball centre).
  Only URDF primitives: no mesh files needed.
-->
<robot name="srs7">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link_white"><color rgba="0.88 0.88 0.86 1"/></material>
  <material name="joint_blue"><color rgba="0.20 0.35 0.60 1"/></material>
  <material name="sensor_black"><color rgba="0.10 0.10 0.10 1"/></material>
  <material name="tool_steel"><color rgba="0.70 0.72 0.75 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.28"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="shoulder_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="150" velocity="1.7"/>
  </joint>
  <link name="shoulder_link">
    <inertial>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="0.006574" ixy="0" ixz="0" iyy="0.006574" iyz="0" izz="0.005635"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="joint_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_pitch" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_housing"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" effort="150" velocity="1.7"/>
  </joint>
  <link name="upper_arm_housing">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.005379" ixy="0" ixz="0" iyy="0.004225" iyz="0" izz="0.005379"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14"/></geometry>
      <material name="joint_blue"/>
    </visual>
  </link>

  <joint name="upper_arm_roll" type="revolute">
    <parent link="upper_arm_housing"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="80" velocity="2.0"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.041875" ixy="0" ixz="0" iyy="0.041875" iyz="0" izz="0.00375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.40"/></geometry>
      <material name="link_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.32"/></geometry>
    </collision>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="elbow_housing"/>
    <origin xyz="0 0 0.40" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" effort="80" velocity="2.0"/>
  </joint>
  <link name="elbow_housing">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00315" ixy="0" ixz="0" iyy="0.0027" iyz="0" izz="0.00315"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="joint_blue"/>
    </visual>
  </link>

  <joint name="forearm_roll" type="revolute">
    <parent link="elbow_housing"/>
    <child link="forearm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" effort="40" velocity="2.5"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <mass value="2.3"/>
      <inertia ixx="0.030317" ixy="0" ixz="0" iyy="0.030317" iyz="0" izz="0.002329"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.39"/></geometry>
      <material name="link_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.195" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.30"/></geometry>
    </collision>
  </link>

  <joint name="wrist_pitch" type="revolute">
    <parent link="forearm"/>
    <child link="wrist_housing"/>
    <origin xyz="0 0 0.39" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" effort="40" velocity="2.5"/>
  </joint>
  <link name="wrist_housing">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.0016075" ixy="0" ixz="0" iyy="0.001215" iyz="0" izz="0.0016075"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.10"/></geometry>
      <material name="joint_blue"/>
    </visual>
  </link>

  <joint name="flange_roll" type="revolute">
    <parent link="wrist_housing"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.054" upper="3.054" effort="20" velocity="3.0"/>
  </joint>
  <link name="flange">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.7"/>
      <inertia ixx="0.000566" ixy="0" ixz="0" iyy="0.000566" iyz="0" izz="0.00056"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.07"/></geometry>
      <material name="link_white"/>
    </visual>
  </link>

  <!-- Six-axis F/T sensor: its frame is the measurement frame, z out of the flange. -->
  <joint name="flange_to_sensor" type="fixed">
    <parent link="flange"/>
    <child link="ft_sensor"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
  </joint>
  <link name="ft_sensor">
    <inertial>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.0001255" ixy="0" ixz="0" iyy="0.0001255" iyz="0" izz="0.0002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.035"/></geometry>
      <material name="sensor_black"/>
    </visual>
  </link>

  <joint name="sensor_to_tool" type="fixed">
    <parent link="ft_sensor"/>
    <child link="tool"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.00017775" ixy="0" ixz="0" iyy="0.00017775" iyz="0" izz="0.000018"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><cylinder radius="0.012" length="0.09"/></geometry>
      <material name="tool_steel"/>
    </visual>
  </link>

  <!-- The ball tip: a massless frame at the ball centre. -->
  <joint name="tool_to_tip" type="fixed">
    <parent link="tool"/>
    <child link="tool_tip"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <link name="tool_tip">
    <visual>
      <geometry><sphere radius="0.01"/></geometry>
      <material name="tool_steel"/>
    </visual>
    <collision>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
  </link>
</robot>
