<?xml version="1.0"?>
<robot name="chain103">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.6553" upper="1.6553" effort="1000" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.1728 0 0" rpy="0 0 0"/>
      <mass value="17.2735"/>
      <inertia ixx="0.013819" ixy="0" ixz="0" iyy="0.178845" iyz="0" izz="0.178845"/>
    </inertial>
  </link>
  <joint name="j2" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.3456 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1580" upper="2.1580" effort="1000" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.2156 0 0" rpy="0 0 0"/>
      <mass value="13.4006"/>
      <inertia ixx="0.010721" ixy="0" ixz="0" iyy="0.213065" iyz="0" izz="0.213065"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="0.4313 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.1584" upper="2.1584" effort="1000" velocity="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.2926 0 0" rpy="0 0 0"/>
      <mass value="14.9297"/>
      <inertia ixx="0.011944" ixy="0" ixz="0" iyy="0.431930" iyz="0" izz="0.431930"/>
    </inertial>
  </link>
</robot>
