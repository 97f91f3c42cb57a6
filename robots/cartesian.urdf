<?xml version="1.0"?>
<!--
  cartesian.urdf - the Cartesian (gantry) manipulator of Bestaoui (1991), Fig. 1.

  Kinematics
    Three prismatic joints in series, named x, y, z, along world x, world y and
    world z. z is vertical and positive upwards, i.e. against gravity (Pinocchio's
    default gravity is (0, 0, -9.81) m/s^2; URDF itself carries no gravity).
    q = 0 is a corner of the workspace: the tool centre point (frame "tool") is then
    at world (0, 0, 0.15) m, 0.15 m above the top of the base plate (z = 0), and
    it moves to (q_x, q_y, 0.15 + q_z).

  Masses (the paper gives only the third one: "the mass of the third axis and the
  load is 4 kg"; the 2 kg of the first two axes are this project's choice,
  REFERENCE.md section 2)
    bridge      moved by x    2 kg
    y_carriage  moved by y    2 kg
    z_column    moved by z    3 kg  (vertical ram + tool flange and fingers)
    load        fixed to z    1 kg  (box held by the tool)
    => mass moved by z = 3 + 1 = 4 kg, by y = 2 + 4 = 6 kg, by x = 2 + 6 = 8 kg, so
       D = diag(8, 6, 4) kg, h = 0, g = (0, 0, 4 * 9.81) = (0, 0, 39.24) N.
    Pinocchio merges the fixed "load" link into the z body, so the z body has 4 kg.
    To study a different load (the paper's tests with m3 = 2 or 6 kg) change only
    the mass of "load" (then m3 = 3 + m_load).
    No other link carries mass: "base" (fixed, no <inertial>) and "tool" (a pure
    frame, no <inertial>).

  Inertias (about each link's centre of mass, homogeneous solids of the visual size;
  they do not enter the dynamics of a purely prismatic chain, but they are
  consistent, positive definite and satisfy the triangle inequality)
    bridge: box a x b x c = 0.10 x 2.00 x 0.12 m, m = 2:
            Ixx = m (b^2 + c^2)/12 = 0.669067, Iyy = m (a^2 + c^2)/12 = 0.004067,
            Izz = m (a^2 + b^2)/12 = 0.668333 kg m^2
    y_carriage: box 0.14 x 0.20 x 0.20 m, m = 2:
            Ixx = 0.013333, Iyy = Izz = 0.009933 kg m^2
    z_column: solid cylinder r = 0.03 m, L = 1.80 m along z, m = 3:
            Ixx = Iyy = m (3 r^2 + L^2)/12 = 0.810675, Izz = m r^2 / 2 = 0.00135 kg m^2
    load: cube 0.08 m, m = 1: Ixx = Iyy = Izz = m (2 * 0.08^2)/12 = 0.001067 kg m^2

  Limits: position 0 .. 1.5 m on each axis (covers the paper's 0.1 -> 0.5 m and
  0.1 -> 1.0 m moves), effort 100 N (the paper's small-amplitude bound; the
  large-amplitude test uses 75 N, set by the caller), velocity 5 m/s.

  Geometry (metres; world origin on the top face of the base plate, at the
  workspace corner reached at q = 0)
    base plate 2.2 x 2.2 x 0.05, top at z = 0, centred under the workspace
    (0.75, 0.75); four posts r = 0.04 up to z = 1.79 at x in {-0.30, 1.80},
    y in {-0.25, 1.75}; two rails along x (2.1 x 0.06 x 0.06) centred at
    z = 1.82, y = -0.25 and y = 1.75.
    bridge frame at (q_x, 0.75, 1.95): beam 0.10 x 2.00 x 0.12 centred 0.12 m behind
    (-x) the column axis, end trucks riding on the rails.
    y_carriage frame at (q_x, q_y, 1.95): a 0.14 x 0.20 x 0.20 block on the beam face.
    z_column frame at the lower end of the ram, (q_x, q_y, 0.25 + q_z): ram
    r = 0.03, 1.80 long going up through the carriage (at q_z = 1.5 its lower end,
    1.75 m, is still below the carriage, 1.85 .. 2.05 m); flange disc and two
    fingers below it; the load cube (0.08 m) between the fingers, centred on the
    tool frame 0.10 m below the ram end.
-->
<robot name="cartesian">

  <material name="grey"><color rgba="0.55 0.55 0.58 1.0"/></material>
  <material name="dark"><color rgba="0.20 0.20 0.22 1.0"/></material>
  <material name="steel"><color rgba="0.75 0.76 0.78 1.0"/></material>
  <material name="blue"><color rgba="0.15 0.35 0.75 1.0"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.10 1.0"/></material>
  <material name="yellow"><color rgba="0.95 0.85 0.15 1.0"/></material>
  <material name="red"><color rgba="0.85 0.15 0.12 1.0"/></material>

  <!-- Fixed frame: base plate, posts, rails. No inertial (fixed, irrelevant). -->
  <link name="base">
    <visual name="base_plate">
      <origin xyz="0.75 0.75 -0.025" rpy="0 0 0"/>
      <geometry><box size="2.2 2.2 0.05"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="post_00">
      <origin xyz="-0.30 -0.25 0.895" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="1.79"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="post_10">
      <origin xyz="1.80 -0.25 0.895" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="1.79"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="post_01">
      <origin xyz="-0.30 1.75 0.895" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="1.79"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="post_11">
      <origin xyz="1.80 1.75 0.895" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="1.79"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="rail_y0">
      <origin xyz="0.75 -0.25 1.82" rpy="0 0 0"/>
      <geometry><box size="2.1 0.06 0.06"/></geometry>
      <material name="steel"/>
    </visual>
    <visual name="rail_y1">
      <origin xyz="0.75 1.75 1.82" rpy="0 0 0"/>
      <geometry><box size="2.1 0.06 0.06"/></geometry>
      <material name="steel"/>
    </visual>
  </link>

  <!-- Axis 1: the bridge, moving along world x on the two rails. -->
  <joint name="x" type="prismatic">
    <parent link="base"/>
    <child link="bridge"/>
    <origin xyz="0 0.75 1.95" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0.0" upper="1.5" effort="100.0" velocity="5.0"/>
  </joint>

  <link name="bridge">
    <inertial>
      <origin xyz="-0.12 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.669067" ixy="0" ixz="0" iyy="0.004067" iyz="0" izz="0.668333"/>
    </inertial>
    <visual name="beam">
      <origin xyz="-0.12 0 0" rpy="0 0 0"/>
      <geometry><box size="0.10 2.0 0.12"/></geometry>
      <material name="blue"/>
    </visual>
    <visual name="end_truck_y0">
      <origin xyz="-0.12 -1.0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.22 0.10 0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="end_truck_y1">
      <origin xyz="-0.12 1.0 -0.06" rpy="0 0 0"/>
      <geometry><box size="0.22 0.10 0.08"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <!-- Axis 2: the carriage, moving along world y on the bridge beam. -->
  <joint name="y" type="prismatic">
    <parent link="bridge"/>
    <child link="y_carriage"/>
    <origin xyz="0 -0.75 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="1.5" effort="100.0" velocity="5.0"/>
  </joint>

  <link name="y_carriage">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.013333" ixy="0" ixz="0" iyy="0.009933" iyz="0" izz="0.009933"/>
    </inertial>
    <visual name="carriage_block">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.14 0.20 0.20"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <!-- Axis 3: the vertical ram, positive upwards (against gravity). -->
  <joint name="z" type="prismatic">
    <parent link="y_carriage"/>
    <child link="z_column"/>
    <origin xyz="0 0 -1.7" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="1.5" effort="100.0" velocity="5.0"/>
  </joint>

  <!-- Frame at the lower end of the ram. 3 kg: ram plus tool flange and fingers. -->
  <link name="z_column">
    <inertial>
      <origin xyz="0 0 0.9" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.810675" ixy="0" ixz="0" iyy="0.810675" iyz="0" izz="0.00135"/>
    </inertial>
    <visual name="ram">
      <origin xyz="0 0 0.9" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="1.8"/></geometry>
      <material name="steel"/>
    </visual>
    <visual name="tool_flange">
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.04"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="finger_left">
      <origin xyz="0.0475 0 -0.09" rpy="0 0 0"/>
      <geometry><box size="0.015 0.03 0.10"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="finger_right">
      <origin xyz="-0.0475 0 -0.09" rpy="0 0 0"/>
      <geometry><box size="0.015 0.03 0.10"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <!-- The load, 1 kg, rigidly held: Pinocchio adds it to the z body (3 + 1 = 4 kg). -->
  <joint name="load_fixed" type="fixed">
    <parent link="z_column"/>
    <child link="load"/>
    <origin xyz="0 0 -0.10" rpy="0 0 0"/>
  </joint>

  <link name="load">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001067" ixy="0" ixz="0" iyy="0.001067" iyz="0" izz="0.001067"/>
    </inertial>
    <visual name="load_box">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.08 0.08"/></geometry>
      <material name="red"/>
    </visual>
  </link>

  <!-- Tool centre point: a pure frame (no inertial, no mass), between the fingers. -->
  <joint name="tool_fixed" type="fixed">
    <parent link="z_column"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.10" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>

</robot>
