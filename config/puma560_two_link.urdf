<?xml version="1.0"?>
<!-- The first two links of the PUMA-560 as in the second seed's eq. (8) (Koski and Osyczka 1990):
     a planar arm in the vertical x-z plane (z up, gravity -z). Each joint turns about -y, so a
     positive angle lifts the link (joint1: link 1's angle from the horizontal; joint2: link 2's
     angle relative to link 1). Link i is a point mass m_i at e_i from its joint with the
     centroidal inertia J_i about the joint axis (a thin rod: no inertia about its own length).
     The payload m3 = 2 kg is not in the file: config/urdf_puma560.yaml puts it at tool0 (L2). -->
<robot name="puma560_two_link">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- -40 .. 220 degrees; speed limit 2 rad/s -->
    <limit lower="-0.6981317007977318" upper="3.839724354387525" effort="1000" velocity="2"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.07 0 0" rpy="0 0 0"/>
      <mass value="17"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.2619" iyz="0" izz="0.2619"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.43 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- -140 .. 140 degrees; speed limit 4 rad/s -->
    <limit lower="-2.443460952792061" upper="2.443460952792061" effort="1000" velocity="4"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.14 0 0" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.0924" iyz="0" izz="0.0924"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link2"/>
    <child link="tool0"/>
    <origin xyz="0.43 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>
</robot>
