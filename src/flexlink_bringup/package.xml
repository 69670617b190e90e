<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flexlink_bringup</name>
  <version>0.1.0</version>
  <description>Launch files, presets and gains, and the flexlink command line.</description>
  <maintainer email="maintainers@flexlink.dev">flexlink maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>flexlink_ros</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>flexlink_msgs</exec_depend>
  <exec_depend>flexlink_sim</exec_depend>
  <exec_depend>flexlink_control</exec_depend>
  <exec_depend>flexlink_tuning</exec_depend>
  <exec_depend>flexlink_record</exec_depend>
  <exec_depend>flexlink_hardware</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <exec_depend>flexlink_ident</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
