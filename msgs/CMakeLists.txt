# taut_msgs as a ROS 2 interface package: the same msg/ and action/ files
# the Rust crate (Cargo.toml here) is checked against, generated for C,
# C++ and Python by rosidl. Build: colcon build, or plain cmake with the
# ROS 2 environment (tests/tests/ros2_interfaces.rs does that).
cmake_minimum_required(VERSION 3.8)
project(taut_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/CableCommand.msg"
  "msg/CalibrationResult.msg"
  "action/MoveTo.action"
  "action/FollowPath.action"
  "action/Calibrate.action"
  "action/CalibrateRouting.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
