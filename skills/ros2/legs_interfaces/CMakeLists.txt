# The FindObject action of the LEGS skill. Builds with plain CMake from the ROS 2 pip wheels
# (scripts/build_ros_interfaces.sh) as well as with colcon on a full ROS 2 install.
cmake_minimum_required(VERSION 3.16)
project(legs_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/FindObject.action"
  DEPENDENCIES geometry_msgs
)

# The pip message wheels export their *__rosidl_generator_py targets with the Python and numpy
# include folders of the machine that built the wheels; point any such target whose folders do not
# exist here at this interpreter's (LEGS_PYTHON_INCLUDE_DIRS, set by the build script).
if(DEFINED LEGS_PYTHON_INCLUDE_DIRS)
  get_directory_property(_imported IMPORTED_TARGETS)
  foreach(_target IN LISTS _imported)
    if(_target MATCHES "__rosidl_generator_py$")
      get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
      set(_missing FALSE)
      foreach(_dir IN LISTS _dirs)
        if(_dir AND NOT EXISTS "${_dir}")
          set(_missing TRUE)
        endif()
      endforeach()
      if(_missing)
        set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${LEGS_PYTHON_INCLUDE_DIRS}")
      endif()
    endif()
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
