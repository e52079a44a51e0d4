<?xml version="1.0"?>
<!-- A finger off the chain mimics 'finger_drive', which does not exist: MimicTargetMissing naming 'finger'. -->
<robot name="mimic_missing">
  <link name="base"/>
  <link name="upper"/>
  <link name="fore"/>
  <link name="tool"/>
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
  <joint name="finger" type="prismatic">
    <parent link="tool"/>
    <child link="finger_link"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="0.04" effort="10" velocity="0.1"/>
    <mimic joint="finger_drive" multiplier="1" offset="0"/>
  </joint>
</robot>
