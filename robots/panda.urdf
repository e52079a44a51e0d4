<!--
  Franka Emika Panda arm (7 DoF), base panda_link0 -> flange panda_link8.
  Written for pickcell (robots/README.md has every number's source).
  Kinematics and position/velocity/effort limits: franka_ros franka_description 0.10.1
  (commit c11f000c, panda.urdf.xacro expanded with default args), reproduced exactly.
  Collision/visual: capsules with the numbers of franka_ros's panda_linkN_sc self-collision
  geometry (cylinder + two spheres = capsule; capsule length = cylinder part); panda_link8
  flange plate is an ESTIMATE. Inertials: masses from Gaz et al. (RA-L 2019) identification
  (franka_description inertial.yaml, not official); centre of mass and inertia are an
  APPROXIMATION: solid capsules of that mass. Acceleration/jerk limits: robots/limits.toml.
-->
<robot name="panda">
  <material name="panda_white"><color rgba="0.9 0.9 0.9 1"/></material>
  <material name="panda_dark"><color rgba="0.25 0.25 0.25 1"/></material>

  <link name="panda_link0">
    <inertial>
      <origin xyz="-0.075 0 0.06" rpy="0 0 0"/>
      <mass value="0.629769"/>
      <inertia ixx="0.00214247414" ixy="0" ixz="0" iyy="0.00252033554" iyz="0" izz="0.00252033554"/>
    </inertial>
    <visual name="panda_link0_capsule_0">
      <origin xyz="-0.075 0 0.06" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.09" length="0.03"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link0_capsule_0">
      <origin xyz="-0.075 0 0.06" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.09" length="0.03"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/>
    <child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>

  <link name="panda_link1">
    <inertial>
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <mass value="4.970684"/>
      <inertia ixx="0.078932249" ixy="0" ixz="0" iyy="0.078932249" iyz="0" izz="0.0189323856"/>
    </inertial>
    <visual name="panda_link1_capsule_0">
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.283"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link1_capsule_0">
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.283"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/>
    <child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>

  <link name="panda_link2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.646926"/>
      <inertia ixx="0.00456568025" ixy="0" ixz="0" iyy="0.00456568025" iyz="0" izz="0.00235804527"/>
    </inertial>
    <visual name="panda_link2_capsule_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.12"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link2_capsule_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/>
    <child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>

  <link name="panda_link3">
    <inertial>
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <mass value="3.228604"/>
      <inertia ixx="0.0269803674" ixy="0" ixz="0" iyy="0.0269803674" iyz="0" izz="0.0119135488"/>
    </inertial>
    <visual name="panda_link3_capsule_0">
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.15"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link3_capsule_0">
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.15"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/>
    <child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>

  <link name="panda_link4">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.587895"/>
      <inertia ixx="0.025321569" ixy="0" ixz="0" iyy="0.025321569" iyz="0" izz="0.0130778773"/>
    </inertial>
    <visual name="panda_link4_capsule_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.12"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link4_capsule_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.12"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/>
    <child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>

  <link name="panda_link5">
    <inertial>
      <origin xyz="0 0.0212688822 -0.225438066" rpy="0 0 0"/>
      <mass value="1.225946"/>
      <inertia ixx="0.0127384274" ixy="0" ixz="0" iyy="0.0112070428" iyz="-0.00248849996" izz="0.00523788068"/>
    </inertial>
    <visual name="panda_link5_capsule_0">
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.1"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual name="panda_link5_capsule_1">
      <origin xyz="0 0.08 -0.13" rpy="0 0 0.08"/>
      <geometry><capsule radius="0.055" length="0.14"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link5_capsule_0">
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><capsule radius="0.09" length="0.1"/></geometry>
    </collision>
    <collision name="panda_link5_capsule_1">
      <origin xyz="0 0.08 -0.13" rpy="0 0 0.08"/>
      <geometry><capsule radius="0.055" length="0.14"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/>
    <child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>

  <link name="panda_link6">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.666555"/>
      <inertia ixx="0.00777090789" ixy="0" ixz="0" iyy="0.00777090789" iyz="0" izz="0.00472349303"/>
    </inertial>
    <visual name="panda_link6_capsule_0">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.08" length="0.08"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link6_capsule_0">
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.08" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/>
    <child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>

  <link name="panda_link7">
    <inertial>
      <origin xyz="0.00936812074 0.00936812074 0.0258982281" rpy="0 0 0"/>
      <mass value="0.735522"/>
      <inertia ixx="0.00453216216" ixy="-0.000237786987" ixz="-0.000386566954" iyy="0.00453216216" iyz="-0.000386566954" izz="0.00200773547"/>
    </inertial>
    <visual name="panda_link7_capsule_0">
      <origin xyz="0 0 0.01" rpy="0 0 0.7853981633974483"/>
      <geometry><capsule radius="0.07" length="0.14"/></geometry>
      <material name="panda_white"/>
    </visual>
    <visual name="panda_link7_capsule_1">
      <origin xyz="0.042426406871192854 0.04242640687119285 0.082" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><capsule radius="0.06" length="0.01"/></geometry>
      <material name="panda_white"/>
    </visual>
    <collision name="panda_link7_capsule_0">
      <origin xyz="0 0 0.01" rpy="0 0 0.7853981633974483"/>
      <geometry><capsule radius="0.07" length="0.14"/></geometry>
    </collision>
    <collision name="panda_link7_capsule_1">
      <origin xyz="0.042426406871192854 0.04242640687119285 0.082" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><capsule radius="0.06" length="0.01"/></geometry>
    </collision>
  </link>

  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/>
    <child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>

  <link name="panda_link8">
    <inertial>
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="3.08333333e-07" ixy="0" ixz="0" iyy="3.08333333e-07" iyz="0" izz="6.125e-07"/>
    </inertial>
    <visual name="panda_link8_cylinder_0">
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.005"/></geometry>
      <material name="panda_dark"/>
    </visual>
    <collision name="panda_link8_cylinder_0">
      <origin xyz="0 0 -0.0025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.005"/></geometry>
    </collision>
  </link>
</robot>
