<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ballbot_localization</name>
  <version>0.1.0</version>
  <description>Monte Carlo localization on an occupancy grid with the laser and the ball-encoder odometry (map -> odom), and the robot's frames: URDF on robot_description, joint states and the body tilt on /tf and /tf_static.</description>
  <maintainer email="dev@ballbot.example">ballbot developers</maintainer>
  <license>Apache-2.0</license>

  <depend>ballbot_dynamics</depend>
  <depend>ballbot_common</depend>
  <depend>ballbot_msgs</depend>
  <depend>rclpy</depend>
  <depend>tf2_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>diagnostic_msgs</depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ballbot_hw_sim</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
