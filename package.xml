<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>balancing_ros</name>
  <version>0.1.0</version>
  <description>
    Optimisation service for the balancing design of robot manipulators: APR 20 spring balancing,
    PUMA-560 counterweight balancing and counterweights for any arm given as URDF, with TLBO and
    comparison optimisers, a model node, an optimiser node and a rosbag2 recorder.
  </description>
  <maintainer email="maintainers@balancing-ros.org">balancing_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>builtin_interfaces</depend>
  <depend>action_msgs</depend>
  <depend>balancing_interfaces</depend>

  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-pymoo</exec_depend>
  <!-- the urdf model's rigid-body dynamics (pip: pin) -->
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>ament_ruff</test_depend>
  <test_depend>python3-mypy</test_depend>
  <test_depend>example-robot-data</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
