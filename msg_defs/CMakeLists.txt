cmake_minimum_required(VERSION 3.16)
project(balancing_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GenerationReport.msg"
  "msg/RunResult.msg"
  "msg/GenerationBatch.msg"
  "srv/EvaluateDesigns.srv"
  "srv/DescribeModel.srv"
  "srv/GetReports.srv"
  "srv/BalancedDescription.srv"
  "action/Optimize.action"
  DEPENDENCIES builtin_interfaces std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
