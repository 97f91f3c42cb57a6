<robot name="unstable_chain">
  <link name="base"/>
  <joint name="j0" type="prismatic">
    <parent link="base"/><child link="l0"/>
    <origin xyz="0 0 0.14605325615768722" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.011705059894816116" upper="0.043918956146448578" effort="860.04844337207203" velocity="1000"/>
  </joint>
  <link name="l0">
    <inertial>
      <origin xyz="0.001668280712730697 0.025522725112902114 0.0014044462647415099" rpy="0 0 0"/>
      <mass value="1.7249944565457975"/>
      <inertia ixx="0.00037611810741796953" ixy="-2.4172000326017305e-05" ixz="-1.0432137290497102e-06" iyy="8.1508379146005837e-06" iyz="-2.0608606783891741e-05" izz="0.00038119214782193008"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="l0"/><child link="l1"/>
    <origin xyz="0.003336561425461394 0.051045450225804229 0.0028088925294830198" rpy="-1.8190242184296261 -0.64488218315983437 2.1411906793099185"/>
    <axis xyz="-0 -1 -0"/>
    <limit lower="-1.7141173036246578" upper="1.9165951645464585" effort="1039.7489249839082" velocity="1000"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.052517221712083381 0.015153480692483776 -0.0040538336075163963" rpy="0 0 0"/>
      <mass value="0.25605290060958064"/>
      <inertia ixx="4.6743362773984975e-05" ixy="-6.2686253152895296e-05" ixz="1.6659597791042346e-05" iyy="0.00024682396846852181" iyz="8.2361397729242261e-06" izz="0.0002739812121587139"/>
    </inertial>
  </link>
  <joint name="j2" type="continuous">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0.10503444342416676 0.030306961384967551 -0.0081076672150327926" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="920.59398237714163" velocity="1000"/>
  </joint>
  <link name="l2">
    <inertial>
      <origin xyz="0 0 0.28491081827031156" rpy="0 0 0"/>
      <mass value="0.028265536446741582"/>
      <inertia ixx="0.00078435433398973812" ixy="0" ixz="0" iyy="0.00078279177117020822" iyz="0" izz="3.752504908157684e-05"/>
    </inertial>
  </link>
  <joint name="j3" type="revolute">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.56982163654062312" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.32595635500852016" upper="2.0158711006568129" effort="1.0397489249839083" velocity="1000"/>
  </joint>
  <link name="l3">
    <inertial>
      <origin xyz="0 0 0.2489921620969682" rpy="0 0 0"/>
      <mass value="27.925007015421091"/>
      <inertia ixx="0.5802920228417916" ixy="0" ixz="0" iyy="0.58896080961647856" iyz="0" izz="0.015073257340235416"/>
    </inertial>
  </link>
</robot>
