# Included with -DCMAKE_PROJECT_INCLUDE=... when msgs/ is built against the
# ROS 2 Jazzy wheels from PyPI (tests/tests/ros2_interfaces.rs): their
# exported *__rosidl_generator_py targets name the Python include directory
# of the image they were built in (/opt/python/cp311-cp311/...), which no
# other machine has. At the end of the configure step, point them at this
# machine's Python headers instead. A regular ROS 2 install needs none of it.
cmake_language(DEFER CALL _taut_wheel_python_includes)
function(_taut_wheel_python_includes)
  get_property(targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(t IN LISTS targets)
    get_target_property(dirs ${t} INTERFACE_INCLUDE_DIRECTORIES)
    if(dirs AND dirs MATCHES "/opt/python/")
      list(FILTER dirs EXCLUDE REGEX "^/opt/python/")
      list(APPEND dirs ${Python3_INCLUDE_DIRS})
      set_target_properties(${t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${dirs}")
    endif()
  endforeach()
endfunction()
