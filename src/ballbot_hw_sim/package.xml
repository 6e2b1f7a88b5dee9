<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ballbot_hw_sim</name>
  <version>0.1.0</version>
  <description>Simulated ballbot hardware driver (IMU, inverse mouse-ball drive, yaw drive, legs, arms, laser) and a Nav2-format map server.</description>
  <maintainer email="dev@ballbot.example">ballbot developers</maintainer>
  <license>Apache-2.0</license>

  <depend>ballbot_dynamics</depend>
  <depend>ballbot_common</depend>
  <depend>ballbot_msgs</depend>
  <depend>rclpy</depend>
  <depend>rosgraph_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>std_msgs</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
