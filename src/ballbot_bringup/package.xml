<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ballbot_bringup</name>
  <version>0.1.0</version>
  <description>Launch descriptions, configuration, the ballbot command line, rosbag record/replay and plots.</description>
  <maintainer email="dev@ballbot.example">ballbot developers</maintainer>
  <license>Apache-2.0</license>

  <depend>ballbot_dynamics</depend>
  <depend>ballbot_common</depend>
  <depend>ballbot_hw_sim</depend>
  <depend>ballbot_control</depend>
  <depend>ballbot_planner</depend>
  <depend>ballbot_msgs</depend>
  <depend>rclpy</depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
