<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ring_sensor_analysis</name>
  <version>0.1.0</version>
  <description>Recording of ring-sensor topics to rosbag2 (MCAP) and scripts that redraw the thesis's beam and ring figures from bags.</description>
  <maintainer email="ring-sensor@example.org">ring-sensor developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ring_sensor_msgs</exec_depend>
  <exec_depend>ring_sensor_sim</exec_depend>
  <exec_depend>ring_sensor_estimator</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
