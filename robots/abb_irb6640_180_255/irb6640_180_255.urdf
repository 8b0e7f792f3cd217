<?xml version="1.0"?>
<!--
  ABB IRB 6640-180/2.55: our own URDF, written from the kinematic table in
  docs/robot-facts.md (ROS-Industrial layout). Units: metres, radians, kg, N, N*m (URDF convention;
  the planning core works in millimetres and converts at the robot boundary).

  - Every link frame is parallel to base_link at zero joint angles.
  - tool0 is the controller's tool0 (flange, +Z out of the flange); at zero joints it sits at
    (1.662, 0, 2.055) m with quaternion wxyz (0.70711, 0, 0.70711, 0).
  - Geometry is primitives only (boxes and cylinders, centre in the link's own frame; a cylinder's
    axis is its +Z). base_link, link_1, link_3 and link_5: one box each, the bounding box of
    ROS-Industrial's collision mesh of the same family (docs/robot-facts.md). link_2, link_4 and
    link_6: several boxes and cylinders each, written by make_shapes.py from slabs of the 2.80
    cell's collision hulls (the same links; the 2.55 forearm is 0.250 m shorter), each enclosing
    its slab, so that no pair of links overlaps at rest (the forearm tube is cylinders about
    joint 4, the flange a cylinder about joint 6, the wrist fork ends in a cylinder about joint 5).
    Visual = collision.
  - Effort limits are plausible placeholders (not published in our sources); they are not used by
    the planner. No inertial data: the planner is purely kinematic.
-->
<robot name="abb_irb6640_180_255">
  <material name="abb_orange">
    <color rgba="1.0 0.43 0.0 1.0"/>
  </material>
  <material name="abb_grey">
    <color rgba="0.35 0.35 0.35 1.0"/>
  </material>

  <!-- ============================== links ============================== -->
  <link name="base_link">
    <visual>
      <origin xyz="-0.123 0 0.131" rpy="0 0 0"/>
      <geometry><box size="1.007 0.720 0.261"/></geometry>
      <material name="abb_grey"/>
    </visual>
    <collision>
      <origin xyz="-0.123 0 0.131" rpy="0 0 0"/>
      <geometry><box size="1.007 0.720 0.261"/></geometry>
    </collision>
  </link>

  <link name="link_1">
    <visual>
      <origin xyz="0.073 -0.023 -0.156" rpy="0 0 0"/>
      <geometry><box size="1.000 0.866 0.820"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.073 -0.023 -0.156" rpy="0 0 0"/>
      <geometry><box size="1.000 0.866 0.820"/></geometry>
    </collision>
  </link>

  <!-- lower arm -->
  <link name="link_2">
    <!-- z -0.197 .. 0.250 -->
    <visual><origin xyz="-0.0148 -0.1817 0.0266" rpy="0 0 0"/><geometry><box size="0.5283 0.4013 0.4468"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.0148 -0.1817 0.0266" rpy="0 0 0"/><geometry><box size="0.5283 0.4013 0.4468"/></geometry></collision>
    <!-- z 0.250 .. 0.500 -->
    <visual><origin xyz="-0.0008 -0.2049 0.3750" rpy="0 0 0"/><geometry><box size="0.5004 0.4122 0.2500"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.0008 -0.2049 0.3750" rpy="0 0 0"/><geometry><box size="0.5004 0.4122 0.2500"/></geometry></collision>
    <!-- z 0.500 .. 0.700 -->
    <visual><origin xyz="0.0025 -0.2362 0.6000" rpy="0 0 0"/><geometry><box size="0.4625 0.3956 0.2000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0025 -0.2362 0.6000" rpy="0 0 0"/><geometry><box size="0.4625 0.3956 0.2000"/></geometry></collision>
    <!-- z 0.700 .. 0.800, x -0.211 .. -0.120 -->
    <visual><origin xyz="-0.1655 -0.2549 0.7500" rpy="0 0 0"/><geometry><box size="0.0909 0.3407 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.1655 -0.2549 0.7500" rpy="0 0 0"/><geometry><box size="0.0909 0.3407 0.1000"/></geometry></collision>
    <!-- z 0.700 .. 0.800, x -0.120 .. 0.120 -->
    <visual><origin xyz="0.0000 -0.2578 0.7500" rpy="0 0 0"/><geometry><box size="0.2400 0.3754 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0000 -0.2578 0.7500" rpy="0 0 0"/><geometry><box size="0.2400 0.3754 0.1000"/></geometry></collision>
    <!-- z 0.700 .. 0.800, x 0.120 .. 0.219 -->
    <visual><origin xyz="0.1693 -0.2574 0.7500" rpy="0 0 0"/><geometry><box size="0.0986 0.3460 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.1693 -0.2574 0.7500" rpy="0 0 0"/><geometry><box size="0.0986 0.3460 0.1000"/></geometry></collision>
    <!-- z 0.800 .. 0.900, x -0.202 .. -0.120 -->
    <visual><origin xyz="-0.1610 -0.2665 0.8500" rpy="0 0 0"/><geometry><box size="0.0821 0.3312 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.1610 -0.2665 0.8500" rpy="0 0 0"/><geometry><box size="0.0821 0.3312 0.1000"/></geometry></collision>
    <!-- z 0.800 .. 0.900, x -0.120 .. 0.120 -->
    <visual><origin xyz="0.0000 -0.2660 0.8500" rpy="0 0 0"/><geometry><box size="0.2400 0.3601 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0000 -0.2660 0.8500" rpy="0 0 0"/><geometry><box size="0.2400 0.3601 0.1000"/></geometry></collision>
    <!-- z 0.800 .. 0.900, x 0.120 .. 0.206 -->
    <visual><origin xyz="0.1632 -0.2660 0.8500" rpy="0 0 0"/><geometry><box size="0.0863 0.3305 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.1632 -0.2660 0.8500" rpy="0 0 0"/><geometry><box size="0.0863 0.3305 0.1000"/></geometry></collision>
    <!-- z 0.900 .. 1.000, x -0.193 .. -0.120 -->
    <visual><origin xyz="-0.1566 -0.2745 0.9500" rpy="0 0 0"/><geometry><box size="0.0732 0.3143 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.1566 -0.2745 0.9500" rpy="0 0 0"/><geometry><box size="0.0732 0.3143 0.1000"/></geometry></collision>
    <!-- z 0.900 .. 1.000, x -0.120 .. 0.120 -->
    <visual><origin xyz="0.0000 -0.2686 0.9500" rpy="0 0 0"/><geometry><box size="0.2400 0.3337 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0000 -0.2686 0.9500" rpy="0 0 0"/><geometry><box size="0.2400 0.3337 0.1000"/></geometry></collision>
    <!-- z 0.900 .. 1.000, x 0.120 .. 0.193 -->
    <visual><origin xyz="0.1564 -0.2736 0.9500" rpy="0 0 0"/><geometry><box size="0.0727 0.3129 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.1564 -0.2736 0.9500" rpy="0 0 0"/><geometry><box size="0.0727 0.3129 0.1000"/></geometry></collision>
    <!-- z 1.000 .. 1.100, x -0.183 .. -0.120 -->
    <visual><origin xyz="-0.1516 -0.2750 1.0500" rpy="0 0 0"/><geometry><box size="0.0632 0.2816 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.1516 -0.2750 1.0500" rpy="0 0 0"/><geometry><box size="0.0632 0.2816 0.1000"/></geometry></collision>
    <!-- z 1.000 .. 1.100, x -0.120 .. 0.120 -->
    <visual><origin xyz="0.0000 -0.2669 1.0500" rpy="0 0 0"/><geometry><box size="0.2400 0.2987 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0000 -0.2669 1.0500" rpy="0 0 0"/><geometry><box size="0.2400 0.2987 0.1000"/></geometry></collision>
    <!-- z 1.000 .. 1.100, x 0.120 .. 0.179 -->
    <visual><origin xyz="0.1496 -0.2750 1.0500" rpy="0 0 0"/><geometry><box size="0.0592 0.2816 0.1000"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.1496 -0.2750 1.0500" rpy="0 0 0"/><geometry><box size="0.0592 0.2816 0.1000"/></geometry></collision>
    <!-- z 1.100 .. 1.175, x -0.166 .. -0.120 -->
    <visual><origin xyz="-0.1428 -0.2610 1.1375" rpy="0 0 0"/><geometry><box size="0.0457 0.2190 0.0750"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.1428 -0.2610 1.1375" rpy="0 0 0"/><geometry><box size="0.0457 0.2190 0.0750"/></geometry></collision>
    <!-- z 1.100 .. 1.175, x -0.120 .. 0.120 -->
    <visual><origin xyz="-0.0000 -0.2561 1.1375" rpy="0 0 0"/><geometry><box size="0.2400 0.2454 0.0750"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.0000 -0.2561 1.1375" rpy="0 0 0"/><geometry><box size="0.2400 0.2454 0.0750"/></geometry></collision>
    <!-- z 1.100 .. 1.175, x 0.120 .. 0.166 -->
    <visual><origin xyz="0.1428 -0.2605 1.1375" rpy="0 0 0"/><geometry><box size="0.0456 0.2180 0.0750"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.1428 -0.2605 1.1375" rpy="0 0 0"/><geometry><box size="0.0456 0.2180 0.0750"/></geometry></collision>
    <!-- z 1.175 .. 1.243, x -0.134 .. -0.120 -->
    <visual><origin xyz="-0.1270 -0.2446 1.1831" rpy="0 0 0"/><geometry><box size="0.0141 0.1399 0.0161"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.1270 -0.2446 1.1831" rpy="0 0 0"/><geometry><box size="0.0141 0.1399 0.0161"/></geometry></collision>
    <!-- z 1.175 .. 1.243, x -0.120 .. 0.120 -->
    <visual><origin xyz="0.0000 -0.2480 1.2085" rpy="0 0 0"/><geometry><box size="0.2400 0.2054 0.0669"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0000 -0.2480 1.2085" rpy="0 0 0"/><geometry><box size="0.2400 0.2054 0.0669"/></geometry></collision>
    <!-- z 1.175 .. 1.243, x 0.120 .. 0.134 -->
    <visual><origin xyz="0.1270 -0.2447 1.1831" rpy="0 0 0"/><geometry><box size="0.0141 0.1407 0.0161"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.1270 -0.2447 1.1831" rpy="0 0 0"/><geometry><box size="0.0141 0.1407 0.0161"/></geometry></collision>
  </link>

  <!-- elbow -->
  <link name="link_3">
    <visual>
      <origin xyz="-0.025 0.053 0.095" rpy="0 0 0"/>
      <geometry><box size="0.512 0.572 0.586"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="-0.025 0.053 0.095" rpy="0 0 0"/>
      <geometry><box size="0.512 0.572 0.586"/></geometry>
    </collision>
  </link>

  <!-- forearm (2.55 m variant): x from -0.2755 to 1.2755 -->
  <link name="link_4">
    <!-- tube x -0.276 .. -0.150, about joint 4 -->
    <visual><origin xyz="-0.2130 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.0924" length="0.1260"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.2130 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.0924" length="0.1260"/></geometry></collision>
    <!-- tube x -0.150 .. 0.000, about joint 4 -->
    <visual><origin xyz="-0.0750 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1046" length="0.1500"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="-0.0750 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1046" length="0.1500"/></geometry></collision>
    <!-- tube x 0.000 .. 0.150, about joint 4 -->
    <visual><origin xyz="0.0750 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1168" length="0.1500"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.0750 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1168" length="0.1500"/></geometry></collision>
    <!-- tube x 0.150 .. 0.300, about joint 4 -->
    <visual><origin xyz="0.2250 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1290" length="0.1500"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.2250 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1290" length="0.1500"/></geometry></collision>
    <!-- tube x 0.300 .. 0.450, about joint 4 -->
    <visual><origin xyz="0.3750 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1413" length="0.1500"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.3750 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1413" length="0.1500"/></geometry></collision>
    <!-- tube and wrist fork x 0.450 .. 0.750 -->
    <visual><origin xyz="0.6000 -0.0060 -0.0000" rpy="0 0 0"/><geometry><box size="0.3000 0.3211 0.2499"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.6000 -0.0060 -0.0000" rpy="0 0 0"/><geometry><box size="0.3000 0.3211 0.2499"/></geometry></collision>
    <!-- tube and wrist fork x 0.750 .. 0.950 -->
    <visual><origin xyz="0.8500 -0.0064 -0.0000" rpy="0 0 0"/><geometry><box size="0.2000 0.3447 0.2589"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="0.8500 -0.0064 -0.0000" rpy="0 0 0"/><geometry><box size="0.2000 0.3447 0.2589"/></geometry></collision>
    <!-- tube and wrist fork x 0.950 .. 1.050 -->
    <visual><origin xyz="1.0000 -0.0050 -0.0000" rpy="0 0 0"/><geometry><box size="0.1000 0.3500 0.2634"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="1.0000 -0.0050 -0.0000" rpy="0 0 0"/><geometry><box size="0.1000 0.3500 0.2634"/></geometry></collision>
    <!-- tube and wrist fork x 1.050 .. 1.142 -->
    <visual><origin xyz="1.0960 -0.0050 -0.0001" rpy="0 0 0"/><geometry><box size="0.0920 0.3500 0.2673"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="1.0960 -0.0050 -0.0001" rpy="0 0 0"/><geometry><box size="0.0920 0.3500 0.2673"/></geometry></collision>
    <!-- rounded fork end, about joint 5 -->
    <visual><origin xyz="1.1420 -0.0043 0.0000" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1344" length="0.3486"/></geometry><material name="abb_orange"/></visual>
    <collision><origin xyz="1.1420 -0.0043 0.0000" rpy="1.5707963267948966 0 0"/><geometry><cylinder radius="0.1344" length="0.3486"/></geometry></collision>
  </link>

  <!-- wrist -->
  <link name="link_5">
    <visual>
      <origin xyz="0.027 0 0" rpy="0 0 0"/>
      <geometry><box size="0.302 0.192 0.205"/></geometry>
      <material name="abb_orange"/>
    </visual>
    <collision>
      <origin xyz="0.027 0 0" rpy="0 0 0"/>
      <geometry><box size="0.302 0.192 0.205"/></geometry>
    </collision>
  </link>

  <!-- flange -->
  <link name="link_6">
    <!-- flange disc, about joint 6 -->
    <visual><origin xyz="-0.0180 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1035" length="0.0370"/></geometry><material name="abb_grey"/></visual>
    <collision><origin xyz="-0.0180 0.0000 0.0000" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.1035" length="0.0370"/></geometry></collision>
  </link>

  <link name="tool0"/>

  <!-- ============================== joints ============================= -->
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
    <limit lower="-1.1345" upper="1.4835" velocity="1.5708" effort="20000"/>
  </joint>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 1.075" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.1416" upper="1.2217" velocity="1.5708" effort="10000"/>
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
    <origin xyz="1.142 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="2.0944" effort="2000"/>
  </joint>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.200 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-6.2832" upper="6.2832" velocity="3.3161" effort="1000"/>
  </joint>

  <joint name="joint_6-tool0" type="fixed">
    <parent link="link_6"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
