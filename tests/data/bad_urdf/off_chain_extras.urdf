<?xml version="1.0"?>
<!-- Valid: the arm of valid_arm.urdf plus, off the chain base -> tool, a floating object, a planar slider and a mimic finger; these must not stop loading the chain. -->
<robot name="off_chain_extras">
  <link name="base"/>
  <link name="upper"/>
  <link name="fore"/>
  <link name="tool"/>
  <link name="object"/>
  <link name="slider"/>
  <link name="finger_drive_link"/>
  <link name="finger_link"/>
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
  <joint name="object_joint" type="floating">
    <parent link="base"/>
    <child link="object"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="slider_joint" type="planar">
    <parent link="base"/>
    <child link="slider"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <joint name="finger_drive" type="prismatic">
    <parent link="tool"/>
    <child link="finger_drive_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
  </joint>
  <joint name="finger" type="prismatic">
    <parent link="tool"/>
    <child link="finger_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
    <mimic joint="finger_drive" multiplier="1" offset="0"/>
  </joint>
</robot>
