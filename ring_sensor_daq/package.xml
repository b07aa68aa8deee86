<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ring_sensor_daq</name>
  <version>0.1.0</version>
  <description>Lifecycle driver publishing ring-sensor accelerometer and motor topics from real hardware (NI-DAQmx, serial MCU stream, file replay).</description>
  <maintainer email="ring-sensor@example.org">ring-sensor developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ring_sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ring_sensor_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <!-- replay of WAV files (scipy.io.wavfile) -->
  <exec_depend>python3-scipy</exec_depend>
  <!-- optional, only for backend nidaqmx: pip install nidaqmx==1.7.0 (and NI's driver) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
