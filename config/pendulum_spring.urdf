<?xml version="1.0"?>
<!-- A one-link pendulum for the zero-free-length spring balance: link "pendulum" turns about
     the y axis at the base's origin; at angle 0 it points straight up (z up, gravity -z). Its
     mass m = 2 kg sits at r = 0.3 m along the link's z axis, so the gravity torque is
     m g r sin(q). A zero-free-length spring from the base point at height a above the joint to
     the link point at b along it (config/urdf_pendulum_spring.yaml) balances it at every angle
     when k a b = m g r. -->
<robot name="pendulum_spring">
  <link name="base_link"/>
  <joint name="joint" type="revolute">
    <parent link="base_link"/>
    <child link="pendulum"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="20" velocity="3"/>
  </joint>
  <link name="pendulum">
    <inertial>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.015" ixy="0" ixz="0" iyy="0.015" iyz="0" izz="0.0001"/>
    </inertial>
  </link>
</robot>
