<?xml version="1.0"?>
<!-- Links loop_a -> loop_b -> loop_c -> loop_a form a closed loop (each has one parent): KinematicLoop. -->
<robot name="kinematic_loop">
  <link name="base"/>
  <link name="upper"/>
  <link name="fore"/>
  <link name="tool"/>
  <link name="loop_a"/>
  <link name="loop_b"/>
  <link name="loop_c"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/>
    <child link="fore"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
  <joint name="tool_mount" type="fixed">
    <parent link="fore"/>
    <child link="tool"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
  </joint>
  <joint name="loop_ab" type="fixed">
    <parent link="loop_a"/>
    <child link="loop_b"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>
  <joint name="loop_bc" type="fixed">
    <parent link="loop_b"/>
    <child link="loop_c"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>
  <joint name="loop_ca" type="fixed">
    <parent link="loop_c"/>
    <child link="loop_a"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
  </joint>
</robot>
