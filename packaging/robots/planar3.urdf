<?xml version="1.0"?>
<!-- The paper's planar 3-link arm (Evain et al., ACC 2016, Sec. IV-B): three uniform beams of
     0.4 m and 3.39 kg/m in the horizontal plane, joints about z, the tip at the end of the third
     beam. Mass m = rho l, inertia m l^2 / 12 about the beam's centre (the same text as
     src/chain/tests/common/mod.rs planar_urdf() builds; written here, not copied). The robot of
     the models' unit tests (src/models/src/robot.rs) and the planar check of
     tests/python/test_robot_fmus.py. -->
<robot name="planar3">
  <link name="base"/>
  <link name="link1">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.356"/><inertia ixx="0" ixy="0" ixz="0" iyy="0.018080000000000002" iyz="0" izz="0.018080000000000002"/></inertial>
  </link>
  <joint name="q1" type="continuous"><parent link="base"/><child link="link1"/><origin xyz="0.0 0 0"/><axis xyz="0 0 1"/></joint>
  <link name="link2">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.356"/><inertia ixx="0" ixy="0" ixz="0" iyy="0.018080000000000002" iyz="0" izz="0.018080000000000002"/></inertial>
  </link>
  <joint name="q2" type="continuous"><parent link="link1"/><child link="link2"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/></joint>
  <link name="link3">
    <inertial><origin xyz="0.2 0 0"/><mass value="1.356"/><inertia ixx="0" ixy="0" ixz="0" iyy="0.018080000000000002" iyz="0" izz="0.018080000000000002"/></inertial>
  </link>
  <joint name="q3" type="continuous"><parent link="link2"/><child link="link3"/><origin xyz="0.4 0 0"/><axis xyz="0 0 1"/></joint>
  <link name="tip"/>
  <joint name="tool" type="fixed"><parent link="link3"/><child link="tip"/><origin xyz="0.4 0 0"/></joint>
</robot>
