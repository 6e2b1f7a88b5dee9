cmake_minimum_required(VERSION 3.8)
project(ballbot_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPose.action"
  "msg/ArmCommand.msg"
  "msg/BallMotorCommand.msg"
  "msg/BallbotState.msg"
  "msg/BodyAngleCommand.msg"
  "msg/Contact.msg"
  "msg/Contacts.msg"
  "msg/DynamicObstacle.msg"
  "msg/HoofContacts.msg"
  "msg/LegCommand.msg"
  "msg/MotionPolicyId.msg"
  "msg/NavigatorStatus.msg"
  "msg/ReferencePoint.msg"
  "msg/ReferenceTrajectory.msg"
  "msg/ShapeTrajectory.msg"
  "msg/YawCommand.msg"
  "srv/ApplyDisturbance.srv"
  "srv/PathFile.srv"
  "srv/PlanShapeTrajectory.srv"
  "srv/ResetSimulation.srv"
  "srv/SetMode.srv"
  "srv/SetObstacles.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
