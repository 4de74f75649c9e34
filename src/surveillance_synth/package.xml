<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>surveillance_synth</name>
  <version>0.1.0</version>
  <description>Surveillance strategy synthesis by belief abstraction and counterexample-guided refinement (ROS-free core), with synthesis and executor nodes.</description>
  <maintainer email="maintainers@users.noreply.surveillancestrategy.example">Surveillance synthesis maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>surveillance_msgs_py</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pymetis (regions: METIS's graph partition) comes from PyPI; rosdep's key for a pip
       package, as for rosbags -->
  <exec_depend>python3-pymetis-pip</exec_depend>
  <!-- Dask distributed (regions, kstar's checks, simulate's campaigns as tasks on a
       cluster) from PyPI, pinned in requirements.txt: the pip keys, as for pymetis -->
  <exec_depend>python3-dask-pip</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- pymavlink (the MAVLink bridge) from PyPI: the pip key -->
  <exec_depend>python3-pymavlink-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
