<robot name="evidence_chain">
  <link name="base"/>
  <joint name="j0" type="prismatic"><parent link="base"/><child link="l0"/><origin xyz="0 0 0.173218" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1.44262" upper="1.35867" effort="1000" velocity="1000"/></joint>
  <link name="l0"><inertial><origin xyz="0 0.0785916 0" rpy="0 0 0"/><mass value="0.0297262"/><inertia ixx="7.53589e-05" ixy="0" ixz="0" iyy="2.09977e-05" iyz="0" izz="6.80439e-05"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="l0"/><child link="l1"/><origin xyz="0 0.157183 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2.87918" upper="2.95202" effort="1000" velocity="1000"/></joint>
  <link name="l1"><inertial><origin xyz="0 0 0.10115" rpy="0 0 0"/><mass value="1.10909"/><inertia ixx="0.00418205" ixy="0" ixz="0" iyy="0.00382639" iyz="0" izz="0.000443446"/></inertial></link>
  <joint name="f1" type="fixed"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.2023" rpy="0 0 0"/></joint>
  <link name="l2"><inertial><origin xyz="0 0 0.138965" rpy="0 0 0"/><mass value="2.32533"/><inertia ixx="0.0161513" ixy="0" ixz="0" iyy="0.0161513" iyz="0" izz="0.00236593"/></inertial></link>
  <joint name="j2" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0 0 0.27793" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-2.49364" upper="2.03749" effort="1000" velocity="1000"/></joint>
  <link name="l3"><inertial><origin xyz="0.450572 0 0" rpy="0 0 0"/><mass value="0.257056"/><inertia ixx="0.00273943" ixy="0" ixz="0" iyy="0.019215" iyz="0" izz="0.0183153"/></inertial></link>
</robot>
