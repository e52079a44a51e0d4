<!--
  AUBO-i3 arm (6 DoF), base base_link -> flange wrist3_Link (no world link; root is base_link).
  Written for pickcell (robots/README.md has every number's source).
  Kinematics: AuboRobot/aubo_robot Noetic aubo_description/urdf/aubo_i3.urdf (commit 6709931),
  same joints, origins and axes (wrist1/wrist3 about -z), but with exact pi and pi/2 where that
  file has 3.1416 / 1.5708 (poses differ from the published file by ~1e-5).
  Position limits +-3.04 (Noetic file). Velocity 1.5 / 1.3 rad/s: aubo_i3_moveit_config
  joint_limits.yaml (the published URDF has velocity="0"). Effort: ESTIMATE (not published):
  1.5 x worst-case static torque with 3 kg payload at the flange, per module class.
  Inertials: the published values of that file (base_link inertial rpy with exact pi/2).
  Collision/visual primitives: ESTIMATES (no meshes here), sized from the link lengths.
  Acceleration limits: robots/limits.toml.
-->
<robot name="aubo_i3">
  <material name="aubo_grey"><color rgba="0.3 0.3 0.3 1"/></material>
  <material name="aubo_light"><color rgba="0.78 0.76 0.74 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="2.1698E-06 0.00017917 0.036984" rpy="0 1.5707963267948966 0"/>
      <mass value="0.97332"/>
      <inertia ixx="0.0015063" ixy="0" ixz="0" iyy="0.0014907" iyz="0" izz="0.0019063"/>
    </inertial>
    <visual name="base_link_cylinder_0">
      <origin xyz="0 0 0.0785" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.157"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <collision name="base_link_cylinder_0">
      <origin xyz="0 0 0.0785" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.157"/></geometry>
    </collision>
  </link>

  <joint name="shoulder_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_Link"/>
    <origin xyz="0 0 0.157" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.04" upper="3.04" effort="55" velocity="1.5"/>
  </joint>

  <link name="shoulder_Link">
    <inertial>
      <origin xyz="-2.9523E-07 0.0037104 -0.0023315" rpy="0 0 0"/>
      <mass value="1.173"/>
      <inertia ixx="0.0026259" ixy="0" ixz="0" iyy="0.0025333" iyz="0" izz="0.0016014"/>
    </inertial>
    <visual name="shoulder_Link_capsule_0">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.06"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <visual name="shoulder_Link_capsule_1">
      <origin xyz="0 0.0595 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.119"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <collision name="shoulder_Link_capsule_0">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.06"/></geometry>
    </collision>
    <collision name="shoulder_Link_capsule_1">
      <origin xyz="0 0.0595 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.119"/></geometry>
    </collision>
  </link>

  <joint name="upperArm_joint" type="revolute">
    <parent link="shoulder_Link"/>
    <child link="upperArm_Link"/>
    <origin xyz="0 0.119 0" rpy="-1.5707963267948966 -1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.04" upper="3.04" effort="55" velocity="1.5"/>
  </joint>

  <link name="upperArm_Link">
    <inertial>
      <origin xyz="0.1186 1.7713E-06 0.0063972" rpy="0 0 0"/>
      <mass value="2.7791"/>
      <inertia ixx="0.0046752" ixy="0" ixz="0.00015757" iyy="0.040156" iyz="0" izz="0.038401"/>
    </inertial>
    <visual name="upperArm_Link_capsule_0">
      <origin xyz="0.133 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.05" length="0.266"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <visual name="upperArm_Link_capsule_1">
      <origin xyz="0.266 0 -0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <collision name="upperArm_Link_capsule_0">
      <origin xyz="0.133 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.05" length="0.266"/></geometry>
    </collision>
    <collision name="upperArm_Link_capsule_1">
      <origin xyz="0.266 0 -0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="foreArm_joint" type="revolute">
    <parent link="upperArm_Link"/>
    <child link="foreArm_Link"/>
    <origin xyz="0.266 0 0" rpy="3.141592653589793 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.04" upper="3.04" effort="55" velocity="1.5"/>
  </joint>

  <link name="foreArm_Link">
    <inertial>
      <origin xyz="0.15095 3.6355E-05 0.1001" rpy="0 0 0"/>
      <mass value="1.5214"/>
      <inertia ixx="0.0014873" ixy="0" ixz="-0.00055006" iyy="0.016144" iyz="0" izz="0.015711"/>
    </inertial>
    <visual name="foreArm_Link_capsule_0">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1"/></geometry>
      <material name="aubo_light"/>
    </visual>
    <visual name="foreArm_Link_capsule_1">
      <origin xyz="0.12825 0 0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.045" length="0.2565"/></geometry>
      <material name="aubo_light"/>
    </visual>
    <visual name="foreArm_Link_capsule_2">
      <origin xyz="0.2565 0 0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.1"/></geometry>
      <material name="aubo_light"/>
    </visual>
    <collision name="foreArm_Link_capsule_0">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.1"/></geometry>
    </collision>
    <collision name="foreArm_Link_capsule_1">
      <origin xyz="0.12825 0 0.1" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.045" length="0.2565"/></geometry>
    </collision>
    <collision name="foreArm_Link_capsule_2">
      <origin xyz="0.2565 0 0.05" rpy="0 0 0"/>
      <geometry><capsule radius="0.045" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="wrist1_joint" type="revolute">
    <parent link="foreArm_Link"/>
    <child link="wrist1_Link"/>
    <origin xyz="0.2565 0 0" rpy="3.141592653589793 0 1.5707963267948966"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.04" upper="3.04" effort="7" velocity="1.3"/>
  </joint>

  <link name="wrist1_Link">
    <inertial>
      <origin xyz="-7.0582E-05 -0.0015345 -0.0029597" rpy="0 0 0"/>
      <mass value="0.63348"/>
      <inertia ixx="0.0009362" ixy="0" ixz="0" iyy="0.00051333" iyz="0" izz="0.00090515"/>
    </inertial>
    <visual name="wrist1_Link_capsule_0">
      <origin xyz="0 0.04125 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.1225"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <collision name="wrist1_Link_capsule_0">
      <origin xyz="0 0.04125 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.1225"/></geometry>
    </collision>
  </link>

  <joint name="wrist2_joint" type="revolute">
    <parent link="wrist1_Link"/>
    <child link="wrist2_Link"/>
    <origin xyz="0 0.1025 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.04" upper="3.04" effort="7" velocity="1.3"/>
  </joint>

  <link name="wrist2_Link">
    <inertial>
      <origin xyz="7.0582E-05 0.0015345 -0.0029597" rpy="0 0 0"/>
      <mass value="0.63348"/>
      <inertia ixx="0.0009362" ixy="0" ixz="0" iyy="0.00051333" iyz="7.4602E-06" izz="0.00090515"/>
    </inertial>
    <visual name="wrist2_Link_capsule_0">
      <origin xyz="0 -0.0145 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.069"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <collision name="wrist2_Link_capsule_0">
      <origin xyz="0 -0.0145 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.045" length="0.069"/></geometry>
    </collision>
  </link>

  <joint name="wrist3_joint" type="revolute">
    <parent link="wrist2_Link"/>
    <child link="wrist3_Link"/>
    <origin xyz="0 -0.094 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.04" upper="3.04" effort="7" velocity="1.3"/>
  </joint>

  <link name="wrist3_Link">
    <inertial>
      <origin xyz="8.8789E-10 0.00040506 -0.01865" rpy="0 0 0"/>
      <mass value="0.13713"/>
      <inertia ixx="6.1911E-05" ixy="0" ixz="0" iyy="5.9471E-05" iyz="2.8126E-07" izz="9.7957E-05"/>
    </inertial>
    <visual name="wrist3_Link_cylinder_0">
      <origin xyz="0 0 -0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.035"/></geometry>
      <material name="aubo_grey"/>
    </visual>
    <collision name="wrist3_Link_cylinder_0">
      <origin xyz="0 0 -0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.035"/></geometry>
    </collision>
  </link>
</robot>
