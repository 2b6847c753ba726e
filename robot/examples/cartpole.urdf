<?xml version="1.0"?>
<!-- A cart-pole drawn in the x-z plane: the cart slides along x on a rail 2 m each way, the pole
     turns about +y and hangs along -z at q = 0; gravity is the world's -z. The pole has no motor
     (effort limit 0); the cart's motor pushes with at most 40 N. -->
<robot name="cartpole">
  <link name="rail">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="4.4 0.04 0.04"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
    </visual>
  </link>
  <joint name="slider" type="prismatic">
    <parent link="rail"/>
    <child link="cart"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="40" velocity="5"/>
  </joint>
  <link name="cart">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <geometry><box size="0.3 0.2 0.15"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
  <joint name="hinge" type="continuous">
    <parent link="cart"/>
    <child link="pole"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" velocity="30"/>
  </joint>
  <link name="pole">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0417" ixy="0" ixz="0" iyy="0.0417" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 1"/></geometry>
      <material name="orange"><color rgba="0.85 0.45 0.2 1"/></material>
    </visual>
  </link>
  <joint name="tip_mount" type="fixed">
    <parent link="pole"/>
    <child link="tip"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
