<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>surveillance_sim</name>
  <version>0.1.0</version>
  <description>Headless surveillance simulator: grid world, line-of-sight sensing, seeded target policies.</description>
  <maintainer email="maintainers@users.noreply.surveillancestrategy.example">Surveillance synthesis maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>surveillance_msgs_py</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>surveillance_synth</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- rosdep has no key for the mcap library itself; mcap-ros2-support (pip) requires it -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- the Foxglove view: foxglove-sdk from pip (rosdep's "-pip" convention) -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <!-- pymavlink (the MAVLink bridge's stand-in autopilot) from PyPI: the pip key -->
  <exec_depend>python3-pymavlink-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
