<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ballbot_dynamics</name>
  <version>0.1.0</version>
  <description>Symbolic Euler-Lagrange models (CasADi) of the cart-pole, planar ballbot, 3D ballbot and 3D ballbot with arms; linearization; shape-accelerated structure. ROS-free.</description>
  <maintainer email="dev@ballbot.example">ballbot developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
