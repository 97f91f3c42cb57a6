<?xml version="1.0"?>
<!--
  ma23.urdf - the first three (revolute) joints of the MA23 arm of Bestaoui (1991),
  Fig. 2: shoulder azimuth, shoulder elevation, elbow.

  PROVENANCE. The MA23 is a French master-slave telemanipulator of the late 1970s /
  early 1980s (La Calhene / CEA). The paper gives no kinematic or inertial data
  for it, and no public source known to this project does either. Every number
  below is an ASSUMPTION chosen for this project: link lengths and masses of the
  order of an early-1980s human-scale telemanipulator arm, homogeneous-solid
  inertia formulas, and masses scaled so that the paper's move
  (q 0.1 -> 0.5 rad on all three joints, |u| <= 100 N m) is feasible with margin.
  Do not read the results as those of the real MA23.

  Kinematics (metres, radians)
    base: fixed column, shoulder azimuth axis = world z at height 0.80.
    shoulder_azimuth: about world z (vertical), origin (0, 0, 0.80) in base.
    shoulder_elevation: about -y of the turret (horizontal), 0.25 above the
      azimuth origin, i.e. the shoulder is 1.05 m above the floor. The axis is -y
      so that positive elevation RAISES the arm; at q = 0 the upper arm lies
      horizontal along the turret x axis (gravity torque on elevation non-zero).
    elbow: parallel to elevation (-y), at the end of the upper arm, 0.45 m from
      the shoulder; at q = 0 the forearm continues the upper arm horizontally,
      positive elbow raises the forearm.
    tool: pure frame (no inertial) at the forearm tip, 0.45 m from the elbow
      (between the gripper fingers). Reach at q = 0: 0.90 m.

  Masses and inertias (about the centre of mass, link frame axes)
    turret (moved by azimuth): 6 kg, solid cylinder r = 0.10, h = 0.25 about z,
      COM 0.125 above the azimuth origin:
      Ixx = Iyy = m (3 r^2 + h^2)/12 = 0.04625, Izz = m r^2 / 2 = 0.03 kg m^2
    upper_arm: 6 kg, L = 0.45, COM at mid-link (0.225, 0, 0), solid cylinder
      r = 0.045 along x:
      Ixx = m r^2 / 2 = 0.006075, Iyy = Izz = m (3 r^2 + L^2)/12 = 0.1042875 kg m^2
    forearm (forearm + wrist + gripper + nominal load lumped): 4 kg, L = 0.45,
      COM at mid-link (0.225, 0, 0), solid cylinder r = 0.035 along x:
      Ixx = 0.00245, Iyy = Izz = m (3 r^2 + L^2)/12 = 0.068725 kg m^2
    The upper arm and forearm masses are below the first guess (8 and 5 kg):
    with 8 / 5 kg the gravity torque on the elevation at q = (0.1, 0.1, 0.1) is
    50 N m and the unconstrained minimum-energy move (0.4 s, T = 10 ms) peaks at
    75 N m; with 6 / 4 kg the gravity torque there is 39.4 N m (elbow 8.65 N m)
    and the move peaks near 59 N m, well inside the 100 N m bound.
    The base carries no inertial (fixed, irrelevant to the dynamics).

  Limits
    effort 100 N m on all three (the paper: -100 N m <= u <= 100 N m),
    velocity 3 rad/s, position: azimuth -3.0 .. 3.0, elevation -2.0 .. 2.0,
    elbow -2.5 .. 2.5 rad (all include the paper's 0.1 .. 0.5 rad).
-->
<robot name="ma23">

  <material name="dark"><color rgba="0.20 0.20 0.22 1.0"/></material>
  <material name="grey"><color rgba="0.60 0.60 0.63 1.0"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.10 1.0"/></material>
  <material name="light"><color rgba="0.85 0.86 0.88 1.0"/></material>
  <material name="blue"><color rgba="0.15 0.35 0.75 1.0"/></material>

  <!-- Fixed base: floor flange and column, up to the azimuth bearing at 0.80 m. -->
  <link name="base">
    <visual name="flange">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.40 0.40 0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="column">
      <origin xyz="0 0 0.415" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.77"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="shoulder_azimuth" type="revolute">
    <parent link="base"/>
    <child link="turret"/>
    <origin xyz="0 0 0.80" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0" upper="3.0" effort="100.0" velocity="3.0"/>
  </joint>

  <!-- Turret: drum plus the clevis carrying the elevation axle. 6 kg. -->
  <link name="turret">
    <inertial>
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.04625" ixy="0" ixz="0" iyy="0.04625" iyz="0" izz="0.03"/>
    </inertial>
    <visual name="drum">
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.10" length="0.16"/></geometry>
      <material name="orange"/>
    </visual>
    <visual name="clevis_left">
      <origin xyz="0 0.065 0.23" rpy="0 0 0"/>
      <geometry><box size="0.10 0.02 0.14"/></geometry>
      <material name="orange"/>
    </visual>
    <visual name="clevis_right">
      <origin xyz="0 -0.065 0.23" rpy="0 0 0"/>
      <geometry><box size="0.10 0.02 0.14"/></geometry>
      <material name="orange"/>
    </visual>
    <visual name="shoulder_axle">
      <origin xyz="0 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.03" length="0.16"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <!-- Axis -y: positive elevation raises the arm; q = 0 is horizontal. -->
  <joint name="shoulder_elevation" type="revolute">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.25" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0" upper="2.0" effort="100.0" velocity="3.0"/>
  </joint>

  <!-- Upper arm, 0.45 m along x, 6 kg, COM at mid-link. -->
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.225 0 0" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.006075" ixy="0" ixz="0" iyy="0.1042875" iyz="0" izz="0.1042875"/>
    </inertial>
    <visual name="shoulder_hub">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.10"/></geometry>
      <material name="light"/>
    </visual>
    <visual name="upper_tube">
      <origin xyz="0.225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.45"/></geometry>
      <material name="light"/>
    </visual>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.5" upper="2.5" effort="100.0" velocity="3.0"/>
  </joint>

  <!-- Forearm with wrist and gripper (and nominal load) lumped: 4 kg at mid-link. -->
  <link name="forearm">
    <inertial>
      <origin xyz="0.225 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.00245" ixy="0" ixz="0" iyy="0.068725" iyz="0" izz="0.068725"/>
    </inertial>
    <visual name="elbow_hub">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="forearm_tube">
      <origin xyz="0.185 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.035" length="0.37"/></geometry>
      <material name="blue"/>
    </visual>
    <visual name="wrist_block">
      <origin xyz="0.39 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.09 0.07"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="finger_left">
      <origin xyz="0.44 0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.012 0.025"/></geometry>
      <material name="dark"/>
    </visual>
    <visual name="finger_right">
      <origin xyz="0.44 -0.03 0" rpy="0 0 0"/>
      <geometry><box size="0.06 0.012 0.025"/></geometry>
      <material name="dark"/>
    </visual>
  </link>

  <!-- Tool centre point between the fingers: a pure frame, no inertial. -->
  <joint name="tool_fixed" type="fixed">
    <parent link="forearm"/>
    <child link="tool"/>
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>

</robot>
