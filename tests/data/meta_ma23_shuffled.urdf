<?xml version="1.0"?>
<!-- tests/test_metamorphic.py: robots/ma23.urdf without visuals, its links and joints in another order in the file -->
<robot name="ma23v">
<link name="turret"><inertial><origin xyz="0 0 0.125" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.04625" ixy="0" ixz="0" iyy="0.04625" iyz="0" izz="0.03"/></inertial></link>
<joint name="elbow" type="revolute"><parent link="upper_arm"/><child link="forearm"/><origin xyz="0.45 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.5" upper="2.5" effort="100.0" velocity="3.0"/></joint>
<link name="forearm"><inertial><origin xyz="0.225 0 0" rpy="0 0 0"/><mass value="4.0"/><inertia ixx="0.00245" ixy="0" ixz="0" iyy="0.068725" iyz="0" izz="0.068725"/></inertial></link>
<link name="base"/>
<link name="tool"/>
<link name="upper_arm"><inertial><origin xyz="0.225 0 0" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.006075" ixy="0" ixz="0" iyy="0.1042875" iyz="0" izz="0.1042875"/></inertial></link>
<joint name="tool_fixed" type="fixed"><parent link="forearm"/><child link="tool"/><origin xyz="0.45 0 0" rpy="0 0 0"/></joint>
<joint name="shoulder_azimuth" type="revolute"><parent link="base"/><child link="turret"/><origin xyz="0 0 0.80" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.0" upper="3.0" effort="100.0" velocity="3.0"/></joint>
<joint name="shoulder_elevation" type="revolute"><parent link="turret"/><child link="upper_arm"/><origin xyz="0 0 0.25" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" effort="100.0" velocity="3.0"/></joint>
</robot>
