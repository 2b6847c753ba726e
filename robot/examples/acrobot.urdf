<?xml version="1.0"?>
<!-- An acrobot drawn in the x-z plane: both joints turn about +y, the links hang along -z at
     q = 0 and gravity is the world's -z. The shoulder has no motor (effort limit 0). -->
<robot name="acrobot">
  <link name="base">
    <visual>
      <geometry><box size="0.12 0.12 0.12"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
    </visual>
  </link>
  <joint name="shoulder" type="continuous">
    <parent link="base"/>
    <child link="upper_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0" velocity="30"/>
  </joint>
  <link name="upper_link">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.0833" ixy="0" ixz="0" iyy="0.0833" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><box size="0.06 0.06 1"/></geometry>
      <material name="blue"><color rgba="0.2 0.4 0.8 1"/></material>
    </visual>
  </link>
  <joint name="elbow" type="continuous">
    <parent link="upper_link"/>
    <child link="lower_link"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" velocity="30"/>
  </joint>
  <link name="lower_link">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.0833" ixy="0" ixz="0" iyy="0.0833" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 1"/></geometry>
      <material name="orange"><color rgba="0.85 0.45 0.2 1"/></material>
    </visual>
  </link>
  <joint name="tip_mount" type="fixed">
    <parent link="lower_link"/>
    <child link="tip"/>
    <origin xyz="0 0 -1" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
