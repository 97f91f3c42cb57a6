<?xml version="1.0"?>
<!-- tests/test_metamorphic.py: the same robot as meta_branched_lr.urdf, the right branch first in the file -->
<robot name="branched">
<link name="base"/>
<link name="turret"><inertial><origin xyz="0 0 0.125" rpy="0 0 0"/><mass value="6.0"/><inertia ixx="0.04625" ixy="0" ixz="0" iyy="0.04625" iyz="0" izz="0.03"/></inertial></link>
<joint name="azimuth" type="revolute"><parent link="base"/><child link="turret"/><origin xyz="0 0 0.80" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3.0" upper="3.0" effort="100.0" velocity="3.0"/></joint>
<joint name="right" type="revolute"><parent link="turret"/><child link="arm_r"/><origin xyz="0 -0.2 0.25" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" effort="100.0" velocity="3.0"/></joint>
<link name="arm_r"><inertial><origin xyz="0.25 0 0" rpy="0 0 0"/><mass value="2.0"/><inertia ixx="0.002" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial></link>
<joint name="left" type="revolute"><parent link="turret"/><child link="arm_l"/><origin xyz="0 0.2 0.25" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.0" upper="2.0" effort="100.0" velocity="3.0"/></joint>
<link name="arm_l"><inertial><origin xyz="0.3 0 0" rpy="0 0 0"/><mass value="3.0"/><inertia ixx="0.003" ixy="0" ixz="0" iyy="0.09" iyz="0" izz="0.09"/></inertial></link>
<joint name="left_elbow" type="revolute"><parent link="arm_l"/><child link="fore_l"/><origin xyz="0.6 0 0" rpy="0 0 0"/><axis xyz="0 -1 0"/><limit lower="-2.5" upper="2.5" effort="100.0" velocity="3.0"/></joint>
<link name="fore_l"><inertial><origin xyz="0.2 0 0" rpy="0 0 0"/><mass value="1.5"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
</robot>
