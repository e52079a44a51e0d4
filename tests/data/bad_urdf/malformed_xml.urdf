<?xml version="1.0"?>
<!-- Malformed XML: the shoulder joint element is never closed. Expect ModelError::Xml naming this file. -->
<robot name="malformed_xml">
  <link name="base"/>
  <link name="upper"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper"/>
    <axis xyz="0 0 1"/>
</robot>
