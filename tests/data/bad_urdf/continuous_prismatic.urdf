<?xml version="1.0"?>
<!-- Valid: a continuous joint 'turn' about z at (0, 0, 0.5), then a prismatic joint 'slide' with origin (0.1, 0.2, 0.3), rpy (0, 0, pi/2) and axis (0, 1, 0), then a fixed tool 0.05 along the slide frame's z. Hand-derived FK in tests/model_errors.rs. -->
<robot name="continuous_prismatic">
  <link name="base"/>
  <link name="carousel"/>
  <link name="carriage"/>
  <link name="tool"/>
  <joint name="turn" type="continuous">
    <parent link="base"/>
    <child link="carousel"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="5" velocity="2"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="carousel"/>
    <child link="carriage"/>
    <origin xyz="0.1 0.2 0.3" rpy="0 0 1.5707963267948966"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.2" upper="0.4" effort="50" velocity="0.5"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="carriage"/>
    <child link="tool"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
  </joint>
</robot>
