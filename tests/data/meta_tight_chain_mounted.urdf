<?xml version="1.0"?>
<!-- tests/test_metamorphic.py: tests/data/tight_chain.urdf mounted on a world link by a fixed joint (translated, yawed 0.7 rad) -->
<robot name="tight_chain">
  <link name="world"/><joint name="mount" type="fixed"><parent link="world"/><child link="base"/><origin xyz="1 -2 0.5" rpy="0 0 0.7"/></joint><link name="base"/>
  <joint name="j0" type="revolute"><parent link="base"/><child link="l0"/><origin xyz="0 0 0.281269" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.23702" upper="2.58342" effort="1000" velocity="1000"/></joint>
  <link name="l0"><inertial><origin xyz="0.344507 0 0" rpy="0 0 0"/><mass value="0.0140187"/><inertia ixx="0.000105191" ixy="0" ixz="0" iyy="0.000607199" iyz="0" izz="0.000607199"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="l0"/><child link="l1"/><origin xyz="0.689013 0 0" rpy="1.9013 1.12589 -0.460864"/><axis xyz="0 0 1"/><limit lower="-2.55384" upper="2.66327" effort="1000" velocity="1000"/></joint>
  <link name="l1"><inertial><origin xyz="0 0.335317 0" rpy="0 0 0"/><mass value="20.0863"/><inertia ixx="0.818731" ixy="0" ixz="0" iyy="0.0748" iyz="0" izz="0.761703"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0.670634 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.73929" upper="2.17025" effort="1000" velocity="1000"/></joint>
  <link name="l2"><inertial><origin xyz="0.173095 0 0" rpy="0 0 0"/><mass value="3.46"/><inertia ixx="0.00616109" ixy="0" ixz="0" iyy="0.0376365" iyz="0" izz="0.0376365"/></inertial></link>
</robot>
