cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# A stand-in for the tf2_msgs interface package of ROS 2 Jazzy (ros2/geometry2), whose
# wheels are not on PyPI: the same interfaces with the same definitions, so the same
# type hashes (RIHS01) and wire format as the real package. It builds only when no
# tf2_msgs is installed on the AMENT_PREFIX_PATH: with an apt install of ROS 2 it
# configures to nothing and leaves the installed package alone.

set(_installed_tf2_msgs "")
get_filename_component(_own_prefix "${CMAKE_INSTALL_PREFIX}" REALPATH)
string(REPLACE ":" ";" _ament_prefixes "$ENV{AMENT_PREFIX_PATH}")
foreach(_prefix IN LISTS _ament_prefixes)
  if(_prefix STREQUAL "")
    continue()
  endif()
  get_filename_component(_real_prefix "${_prefix}" REALPATH)
  if(NOT _real_prefix STREQUAL _own_prefix AND
     EXISTS "${_real_prefix}/share/ament_index/resource_index/packages/tf2_msgs")
    set(_installed_tf2_msgs "${_real_prefix}")
    break()
  endif()
endforeach()

if(_installed_tf2_msgs)
  message(STATUS "tf2_msgs is installed in ${_installed_tf2_msgs}: "
                 "the workspace's stand-in builds and installs nothing")
  return()
endif()
message(STATUS "tf2_msgs is not installed on the AMENT_PREFIX_PATH: building the stand-in")

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  "action/LookupTransform.action"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
