<?xml version="1.0"?>
<!-- tests/test_metamorphic.py: robots/ma23.urdf with the upper arm split in two 3 kg halves welded by a fixed joint rotated 90 deg about z (same total inertia) -->
<robot name="ma23split">
<link name="base"/>
<link name="turret"><inertial><origin xyz="0 0 0.125" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.04625" ixy="0" ixz="0" iyy="0.04625" iyz="0" izz="0.03"/></inertial></link>
<joint name="shoulder_azimuth" type="revolute"><parent link="base"/><child link="turret"/><origin xyz="0 0 0.80" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.0" upper="3.0" effort="100.0" velocity="3.0"/></joint>
<joint name="shoulder_elevation" type="revolute"><parent link="turret"/><child link="ua1"/><origin xyz="0 0 0.25" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" effort="100.0" velocity="3.0"/></joint>
<link name="ua1"><inertial><origin xyz="0.125 0 0" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.0030375" ixy="0" ixz="0" iyy="0.02214375" iyz="0" izz="0.02214375"/></inertial></link>
<joint name="weld" type="fixed"><parent link="ua1"/><child link="ua2"/><origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/></joint>
<link name="ua2"><inertial><origin xyz="0 -0.225 0" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.02214375" ixy="0" ixz="0" iyy="0.0030375" iyz="0" izz="0.02214375"/></inertial></link>
<joint name="elbow" type="revolute"><parent link="ua2"/><child link="forearm"/><origin xyz="0 -0.35 0" rpy="0 0 -1.5707963267948966"/><axis xyz="0 -1 0"/><limit lower="-2.5" upper="2.5" effort="100.0" velocity="3.0"/></joint>
<link name="forearm"><inertial><origin xyz="0.225 0 0" rpy="0 0 0"/><mass value="4.0"/><inertia ixx="0.00245" ixy="0" ixz="0" iyy="0.068725" iyz="0" izz="0.068725"/></inertial></link>
<joint name="tool_fixed" type="fixed"><parent link="forearm"/><child link="tool"/><origin xyz="0.45 0 0" rpy="0 0 0"/></joint>
<link name="tool"/>
</robot>
