cmake_minimum_required(VERSION 3.8)
project(friction_msgs)

find_package(ament_cmake REQUIRED)
find_package(ament_cmake_python REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

set(msg_files
  "msg/ChassisSignals.msg"
  "msg/RoadSurfaceMeasurement.msg"
  "msg/RoadTruth.msg"
  "msg/TyreFrictionMeasurement.msg"
  "msg/RoadClassification.msg"
  "msg/ParticleSet.msg"
  "msg/FrictionEstimate.msg"
  "msg/RoadTypeEvidence.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs
)

# Workaround for the PyPI ROS 2 wheels: their exported *__rosidl_generator_pyExport.cmake files
# name include directories of the machine that built the wheels (/opt/python/...), which makes
# CMake's generate step fail ("includes non-existent path"). Drop the entries that do not exist.
# On an apt install of ROS 2 every path exists and this loop changes nothing.
function(_friction_msgs_drop_missing_includes)
  get_directory_property(_targets IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()
_friction_msgs_drop_missing_includes()

# Shared Python code of the workspace (bag I/O, message conversion, CLI errors); plain Python.
ament_python_install_package(friction_io)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
