<?xml version="1.0"?>
<!--
  oac_arm7: a 7-DOF serial arm written for the oac_drake project, with the
  kinematic layout of the KUKA LBR iiwa 14 class (shoulder 0.36 m, upper arm
  0.42 m, forearm 0.40 m, wrist-to-flange 0.126 m). All numbers are our own.
  Straight-up pose at q = 0, z up. Every link frame sits at its joint origin
  with identity rotation at q = 0. The root link is `base`; there is no world
  link or joint: weld `base` to the world in code.
  Inertias are solid cylinders of the link radius and segment length, CoM at
  mid-segment. Collision: capsules (drake:capsule); base: cylinder.
-->
<robot name="oac_arm7" xmlns:drake="http://drake.mit.edu">

  <material name="oac_orange">
    <color rgba="1.0 0.5 0.1 1"/>
  </material>
  <material name="oac_grey">
    <color rgba="0.5 0.5 0.5 1"/>
  </material>

  <link name="base">
    <inertial>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="2.283594e-02" ixy="0" ixz="0" iyy="2.283594e-02" iyz="0" izz="2.500000e-02"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.1" length="0.1575"/>
      </geometry>
      <material name="oac_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.1" length="0.1575"/>
      </geometry>
    </collision>
  </link>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="1.856875e-02" ixy="0" ixz="0" iyy="1.856875e-02" iyz="0" izz="9.800000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.2025"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.07" length="0.2025"/>
      </geometry>
    </collision>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.10225" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="1.884008e-02" ixy="0" ixz="0" iyy="1.884008e-02" iyz="0" izz="9.800000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10225" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.2045"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10225" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.07" length="0.2045"/>
      </geometry>
    </collision>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="1.783257e-02" ixy="0" ixz="0" iyy="1.783257e-02" iyz="0" izz="8.575000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.2155"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.07" length="0.2155"/>
      </geometry>
    </collision>
  </link>

  <link name="link4">
    <inertial>
      <origin xyz="0 0 0.09225" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="1.421591e-02" ixy="0" ixz="0" iyy="1.421591e-02" iyz="0" izz="8.575000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09225" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.1845"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09225" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.07" length="0.1845"/>
      </geometry>
    </collision>
  </link>

  <link name="link5">
    <inertial>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="1.192505e-02" ixy="0" ixz="0" iyy="1.192505e-02" iyz="0" izz="4.500000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.2155"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.06" length="0.2155"/>
      </geometry>
    </collision>
  </link>

  <link name="link6">
    <inertial>
      <origin xyz="0 0 0.0405" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="2.109150e-03" ixy="0" ixz="0" iyy="2.109150e-03" iyz="0" izz="2.250000e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0405" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="0.081"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0405" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.05" length="0.081"/>
      </geometry>
    </collision>
  </link>

  <link name="link7">
    <inertial>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <mass value="0.6"/>
      <inertia ixx="4.762500e-04" ixy="0" ixz="0" iyy="4.762500e-04" iyz="0" izz="7.500000e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="0.045"/>
      </geometry>
      <material name="oac_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry>
        <drake:capsule radius="0.05" length="0.045"/>
      </geometry>
    </collision>
  </link>

  <link name="ee">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.600000e-05" ixy="0" ixz="0" iyy="3.600000e-05" iyz="0" izz="3.600000e-05"/>
    </inertial>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="320" velocity="1.48"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2025" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="320" velocity="1.48"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.2045" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="176" velocity="1.75"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.09" upper="2.09" effort="176" velocity="1.31"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="joint5" type="revolute">
    <parent link="link4"/>
    <child link="link5"/>
    <origin xyz="0 0 0.1845" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="110" velocity="2.27"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="joint6" type="revolute">
    <parent link="link5"/>
    <child link="link6"/>
    <origin xyz="0 0 0.2155" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="40" velocity="2.36"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="joint7" type="revolute">
    <parent link="link6"/>
    <child link="link7"/>
    <origin xyz="0 0 0.081" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05" upper="3.05" effort="40" velocity="2.36"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="ee_fixed" type="fixed">
    <parent link="link7"/>
    <child link="ee"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>

  <transmission name="joint1_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint1_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="joint2_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint2_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="joint3_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint3">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint3_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="joint4_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint4">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint4_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="joint5_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint5">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint5_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="joint6_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint6">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint6_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="joint7_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint7">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="joint7_motor">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>

  <!-- link5..link7 capsules overlap near the compact wrist; do not
       collide them with each other (they cannot meaningfully touch). -->
  <drake:collision_filter_group name="wrist">
    <drake:member link="link5"/>
    <drake:member link="link6"/>
    <drake:member link="link7"/>
    <drake:ignored_collision_filter_group name="wrist"/>
  </drake:collision_filter_group>

</robot>
