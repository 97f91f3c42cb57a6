<?xml version="1.0"?>
<!-- tests/test_metamorphic.py: robots/ma23.urdf without visuals, every link and joint renamed -->
<robot name="ma23v">
<link name="B"/>
<link name="L1"><inertial><origin xyz="0 0 0.125" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.04625" ixy="0" ixz="0" iyy="0.04625" iyz="0" izz="0.03"/></inertial></link>
<joint name="a" type="revolute"><parent link="B"/><child link="L1"/><origin xyz="0 0 0.80" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.0" upper="3.0" effort="100.0" velocity="3.0"/></joint>
<joint name="b" type="revolute"><parent link="L1"/><child link="L2"/><origin xyz="0 0 0.25" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" effort="100.0" velocity="3.0"/></joint>
<link name="L2"><inertial><origin xyz="0.225 0 0" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.006075" ixy="0" ixz="0" iyy="0.1042875" iyz="0" izz="0.1042875"/></inertial></link>
<joint name="c" type="revolute"><parent link="L2"/><child link="L3"/><origin xyz="0.45 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.5" upper="2.5" effort="100.0" velocity="3.0"/></joint>
<link name="L3"><inertial><origin xyz="0.225 0 0" rpy="0 0 0"/><mass value="4.0"/><inertia ixx="0.00245" ixy="0" ixz="0" iyy="0.068725" iyz="0" izz="0.068725"/></inertial></link>
<joint name="d" type="fixed"><parent link="L3"/><child link="T"/><origin xyz="0.45 0 0" rpy="0 0 0"/></joint>
<link name="T"/>
</robot>
