<?xml version="1.0"?>
<!--
  ABB IRB 6640-185/2.80: our own URDF, written from ABB's joint figures as ROS-Industrial's
  abb_irb6640_support uses them (source, commit and licence in NOTICE). Units: metres, radians (URDF convention; the planning core works in
  millimetres and converts at the robot boundary).

  - Every link frame is parallel to base_link at zero joint angles.
  - tool0 is the controller's tool0 (flange, +Z out of the flange); at zero joints it sits at
    (1.912, 0, 2.055) m with quaternion wxyz (0.70711, 0, 0.70711, 0).
  - Visual meshes: visual/*.glb, ROS-Industrial's Collada meshes decimated (make_meshes.py); link_1
    has no visual mesh in the source, its collision mesh stands in. Collision: collision/*.stl, the
    convex hulls of ROS-Industrial's collision meshes. All in metres, in each link's own frame.
  - The balancer (cylinder_link on link_1, piston_link on link_2) follows joint_2 through mimic
    joints with the multipliers of the ROS-I model (-0.25 and -1.25, an approximation of the real
    linkage). Tools that do not read mimic joints see two more joints; workbench.robot.kinematics
    evaluates them from joint_2.
  - Effort limits are placeholders (not published in our sources, not used by the planner).
-->
<robot name="abb_irb6640_185_280">
  <!-- base -->
  <link name="base_link">
    <visual><geometry><mesh filename="visual/base_link.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/base_link.stl"/></geometry></collision>
  </link>
  <!-- rotating base (axis 1) -->
  <link name="link_1">
    <visual><geometry><mesh filename="visual/link_1.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/link_1.stl"/></geometry></collision>
  </link>
  <!-- lower arm -->
  <link name="link_2">
    <visual><geometry><mesh filename="visual/link_2.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/link_2.stl"/></geometry></collision>
  </link>
  <!-- elbow -->
  <link name="link_3">
    <visual><geometry><mesh filename="visual/link_3.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/link_3.stl"/></geometry></collision>
  </link>
  <!-- forearm (2.80 m variant) -->
  <link name="link_4">
    <visual><geometry><mesh filename="visual/link_4.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/link_4.stl"/></geometry></collision>
  </link>
  <!-- wrist -->
  <link name="link_5">
    <visual><geometry><mesh filename="visual/link_5.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/link_5.stl"/></geometry></collision>
  </link>
  <!-- flange -->
  <link name="link_6">
    <visual><geometry><mesh filename="visual/link_6.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/link_6.stl"/></geometry></collision>
  </link>
  <!-- balancer cylinder (pivots on link_1) -->
  <link name="cylinder_link">
    <visual><geometry><mesh filename="visual/cylinder_link.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/cylinder_link.stl"/></geometry></collision>
  </link>
  <!-- balancer piston (pivots on link_2) -->
  <link name="piston_link">
    <visual><geometry><mesh filename="visual/piston_link.glb"/></geometry></visual>
    <collision><geometry><mesh filename="collision/piston_link.stl"/></geometry></collision>
  </link>
  <link name="tool0"/>
  <!-- limits: lower/upper rad, velocity rad/s (max axis speed), effort N*m (placeholder) -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.780" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967" upper="2.967" velocity="1.7453" effort="20000"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.320 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.134" upper="1.4855" velocity="1.5707" effort="20000"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 1.075" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.142" upper="1.222" velocity="1.5707" effort="10000"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.200" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-5.236" upper="5.236" velocity="2.9671" effort="2000"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="1.392 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="2.094" velocity="2.4435" effort="2000"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.200 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.283" upper="6.283" velocity="3.3161" effort="1000"/>
  </joint>
  <joint name="joint_6-tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
  <!-- balancer: mimic joints of joint_2 (limits wide enough for joint_2 times the multiplier) -->
  <joint name="joint_cylinder" type="revolute">
    <parent link="link_1"/>
    <child link="cylinder_link"/>
    <origin xyz="-0.3647 0 -0.1455" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" velocity="3.0" effort="0"/>
    <mimic joint="joint_2" multiplier="-0.25" offset="0"/>
  </joint>
  <joint name="joint_piston" type="revolute">
    <parent link="link_2"/>
    <child link="piston_link"/>
    <origin xyz="-0.22 0 -0.0672" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="3.1416" velocity="3.0" effort="0"/>
    <mimic joint="joint_2" multiplier="-1.25" offset="0"/>
  </joint>
</robot>
