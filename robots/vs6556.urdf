<!--
  DENSO VS-6556 arm (6 DoF), base base_link -> flange face J6. DERIVED model: no published
  URDF of this arm exists. Written for pickcell (robots/README.md has every number's source).
  Kinematics: DENSO ROSConverter style (links J1..J6, joints joint_1..joint_6, pure-translation
  origins, q = 0 arm straight up), from the modified-DH table of PyPI robotkinematicscatalogue
  1.1.2 (Denso_VS_6556), which the MECC 2022 DENSO 6556W standard-DH table confirms.
  Position limits: that table (deg). Velocities: DENSO data-sheet joint speeds as quoted by
  third-party public sources (unverified). Effort: ESTIMATE (1.5 x worst-case static torque,
  7 kg payload at the flange). Masses: ESTIMATE (about 36 kg total, distributed by hand);
  inertia of solid primitives. Collision/visual primitives: ESTIMATES (no meshes).
  Acceleration limits (estimated): robots/limits.toml.
-->
<robot name="vs6556">
  <material name="denso_white"><color rgba="0.92 0.92 0.9 1"/></material>
  <material name="denso_dark"><color rgba="0.25 0.25 0.25 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="11.0"/>
      <inertia ixx="0.0699416667" ixy="0" ixz="0" iyy="0.0699416667" iyz="0" izz="0.06655"/>
    </inertial>
    <visual name="base_link_cylinder_0">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.2"/></geometry>
      <material name="denso_white"/>
    </visual>
    <collision name="base_link_cylinder_0">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.2"/></geometry>
    </collision>
  </link>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="J1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="143" velocity="4.581489286485115"/>
  </joint>

  <link name="J1">
    <inertial>
      <origin xyz="0.0413154205 0 0.28559595" rpy="0 0 0"/>
      <mass value="9.0"/>
      <inertia ixx="0.0843258524" ixy="0" ixz="-0.0183703419" iyy="0.0793495384" iyz="0" izz="0.0745563894"/>
    </inertial>
    <visual name="J1_cylinder_0">
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.15"/></geometry>
      <material name="denso_white"/>
    </visual>
    <visual name="J1_capsule_1">
      <origin xyz="0.075 0 0.335" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.095" length="0.12"/></geometry>
      <material name="denso_white"/>
    </visual>
    <collision name="J1_cylinder_0">
      <origin xyz="0 0 0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.15"/></geometry>
    </collision>
    <collision name="J1_capsule_1">
      <origin xyz="0.075 0 0.335" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.095" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="joint_2" type="revolute">
    <parent link="J1"/>
    <child link="J2"/>
    <origin xyz="0.075 0 0.335" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.7453292519943295" upper="2.356194490192345" effort="143" velocity="4.1887902047863905"/>
  </joint>

  <link name="J2">
    <inertial>
      <origin xyz="0 0 0.182828571" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.104261594" ixy="0" ixz="0" iyy="0.0981415943" iyz="0" izz="0.0268816"/>
    </inertial>
    <visual name="J2_capsule_0">
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><capsule radius="0.08" length="0.27"/></geometry>
      <material name="denso_white"/>
    </visual>
    <visual name="J2_capsule_1">
      <origin xyz="0 0 0.27" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.08" length="0.1"/></geometry>
      <material name="denso_white"/>
    </visual>
    <collision name="J2_capsule_0">
      <origin xyz="0 0 0.135" rpy="0 0 0"/>
      <geometry><capsule radius="0.08" length="0.27"/></geometry>
    </collision>
    <collision name="J2_capsule_1">
      <origin xyz="0 0 0.27" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.08" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="joint_3" type="revolute">
    <parent link="J2"/>
    <child link="J3"/>
    <origin xyz="0 0 0.27" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.076941809873252" upper="2.897246558310587" effort="61" velocity="5.235987755982989"/>
  </joint>

  <link name="J3">
    <inertial>
      <origin xyz="-0.0420221351 0 0.0326838829" rpy="0 0 0"/>
      <mass value="4.5"/>
      <inertia ixx="0.0328199187" ixy="0" ixz="0.00705646312" iyy="0.0357383222" iyz="0" izz="0.0283889424"/>
    </inertial>
    <visual name="J3_capsule_0">
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.085" length="0.1"/></geometry>
      <material name="denso_white"/>
    </visual>
    <visual name="J3_capsule_1">
      <origin xyz="-0.09 0 0.07" rpy="0 0 0"/>
      <geometry><capsule radius="0.075" length="0.14"/></geometry>
      <material name="denso_white"/>
    </visual>
    <collision name="J3_capsule_0">
      <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.085" length="0.1"/></geometry>
    </collision>
    <collision name="J3_capsule_1">
      <origin xyz="-0.09 0 0.07" rpy="0 0 0"/>
      <geometry><capsule radius="0.075" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="joint_4" type="revolute">
    <parent link="J3"/>
    <child link="J4"/>
    <origin xyz="-0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.3161255787892263" upper="3.3161255787892263" effort="8" velocity="5.235987755982989"/>
  </joint>

  <link name="J4">
    <inertial>
      <origin xyz="0 0 0.224944781" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.0212221835" ixy="0" ixz="0" iyy="0.0188735032" iyz="0" izz="0.00723514903"/>
    </inertial>
    <visual name="J4_capsule_0">
      <origin xyz="0 0 0.165" rpy="0 0 0"/>
      <geometry><capsule radius="0.065" length="0.05"/></geometry>
      <material name="denso_white"/>
    </visual>
    <visual name="J4_capsule_1">
      <origin xyz="0 0 0.295" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.055" length="0.09"/></geometry>
      <material name="denso_white"/>
    </visual>
    <collision name="J4_capsule_0">
      <origin xyz="0 0 0.165" rpy="0 0 0"/>
      <geometry><capsule radius="0.065" length="0.05"/></geometry>
    </collision>
    <collision name="J4_capsule_1">
      <origin xyz="0 0 0.295" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.055" length="0.09"/></geometry>
    </collision>
  </link>

  <joint name="joint_5" type="revolute">
    <parent link="J4"/>
    <child link="J5"/>
    <origin xyz="0 0 0.295" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="8" velocity="5.235987755982989"/>
  </joint>

  <link name="J5">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="1.3"/>
      <inertia ixx="0.002218125" ixy="0" ixz="0" iyy="0.002218125" iyz="0" izz="0.00131625"/>
    </inertial>
    <visual name="J5_cylinder_0">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
      <material name="denso_white"/>
    </visual>
    <collision name="J5_cylinder_0">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="joint_6" type="revolute">
    <parent link="J5"/>
    <child link="J6"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="8" velocity="8.377580409572781"/>
  </joint>

  <link name="J6">
    <inertial>
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="3.16666667e-05" ixy="0" ixz="0" iyy="3.16666667e-05" iyz="0" izz="6.25e-05"/>
    </inertial>
    <visual name="J6_cylinder_0">
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.005"/></geometry>
      <material name="denso_dark"/>
    </visual>
    <collision name="J6_cylinder_0">
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.005"/></geometry>
    </collision>
  </link>
</robot>
