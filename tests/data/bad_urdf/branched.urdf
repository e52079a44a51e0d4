<?xml version="1.0"?>
<!-- Valid tree with two branches off 'upper' (fore_a, fore_b). Chain fore_a -> fore_b: NoSerialChain (fore_b is on a sibling branch). -->
<robot name="branched">
  <link name="base"/>
  <link name="upper"/>
  <link name="fore_a"/>
  <link name="fore_b"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
  <joint name="elbow_a" type="revolute">
    <parent link="upper"/>
    <child link="fore_a"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
  <joint name="elbow_b" type="revolute">
    <parent link="upper"/>
    <child link="fore_b"/>
    <origin xyz="0 0.1 0.3" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="10" velocity="1.5"/>
  </joint>
</robot>
