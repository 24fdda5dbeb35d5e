<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ihpe_ros</name>
  <version>0.1.0</version>
  <description>
    Interactive hand pose estimation (IHPE) from depth images: tracks one hand's 21 joints and
    its stretched-out fingers from a depth camera, and a click/zoom gesture node.
  </description>
  <maintainer email="ihpe-ros@example.org">ihpe_ros authors</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <!-- rosbags (offline replay and the tests) has no Ubuntu package, only pip; a pip rosdep key
       would make `rosdep install` run pip against Ubuntu 24.04's externally managed Python
       (PEP 668), so it is left out: `pip install rosbags` (see README). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
