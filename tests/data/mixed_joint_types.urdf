<?xml version="1.0"?>
<robot name="mixed">
  <link name="base"><inertial><mass value="5"/><origin xyz="0 0 0"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l1"><inertial><mass value="2"/><origin xyz="0.1 0 0"/><inertia ixx="0.01" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1.5"/><origin xyz="0 0 0.05"/><inertia ixx="0.01" iyy="0.01" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l3"><inertial><mass value="1"/><origin xyz="0.15 0 0"/><inertia ixx="0.002" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l4"><inertial><mass value="0.5"/><origin xyz="0.05 0 0"/><inertia ixx="0.001" iyy="0.002" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tool"/>
  <joint name="base_yaw" type="continuous"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit effort="50" velocity="2"/><dynamics damping="0.5" friction="0"/></joint>
  <joint name="lift" type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/><axis xyz="0 0 1"/><limit lower="-0.2" upper="0.3" effort="100" velocity="0.5"/><dynamics damping="5"/></joint>
  <joint name="elbow" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="30" velocity="3"/><dynamics damping="0.2"/></joint>
  <joint name="wrist" type="revolute"><parent link="l3"/><child link="l4"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5" effort="10" velocity="4"/><dynamics damping="0.1"/></joint>
  <joint name="tool_fixed" type="fixed"><parent link="l4"/><child link="tool"/><origin xyz="0.1 0 0"/></joint>
</robot>
