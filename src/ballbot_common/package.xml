<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ballbot_common</name>
  <version>0.1.0</version>
  <description>rclpy plumbing shared by the ballbot nodes: parameters declared from config YAML, the node main loop with clean shutdown, a low-overhead single-threaded executor, QoS profiles, publication counting.</description>
  <maintainer email="dev@ballbot.example">ballbot developers</maintainer>
  <license>Apache-2.0</license>

  <depend>ballbot_dynamics</depend>  <!-- config.load_yaml -->
  <depend>rclpy</depend>
  <depend>builtin_interfaces</depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>std_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
