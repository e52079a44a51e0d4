<?xml version="1.0"?>
<!-- A fixed joint off the chain base -> tool carries a limit with lower (1) above upper (-1). Fixed joints have no range, so this may be ignored or refused with LimitsInverted, but must not panic. -->
<robot name="limits_inverted_off_chain">
  <link name="base"/>
  <link name="upper"/>
  <link name="fore"/>
  <link name="tool"/>
  <link name="camera"/>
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
  <joint name="camera_mount" type="fixed">
    <parent link="base"/>
    <child link="camera"/>
    <origin xyz="0.3 0 0.5" rpy="0 0 0"/>
    <limit lower="1" upper="-1" effort="0" velocity="0"/>
  </joint>
</robot>
