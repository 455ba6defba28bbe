# Given to CMake as -DCMAKE_PROJECT_INCLUDE=... by tools/build.sh when ROS 2 comes from PyPI wheels.
#
# The ROS 2 Jazzy wheels were built in a manylinux container, and their CMake exports hard-code
# that container's Python and NumPy include directories (/opt/python/cp311-cp311/...). CMake
# refuses imported targets whose include directories do not exist. At the end of configure, this
# rewrites those directories on every imported target to the ones of the Python that builds.

function(_whisker_fix_wheel_include_dirs)
  find_package(Python3 REQUIRED COMPONENTS Interpreter)
  execute_process(
    COMMAND "${Python3_EXECUTABLE}" -c
      "import sysconfig, numpy; print(sysconfig.get_paths()['include']); print(numpy.get_include())"
    OUTPUT_VARIABLE _paths OUTPUT_STRIP_TRAILING_WHITESPACE)
  string(REPLACE "\n" ";" _paths "${_paths}")
  list(GET _paths 0 _python_include)
  list(GET _paths 1 _numpy_include)
  get_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs OR NOT _dirs MATCHES "/opt/python/")
      continue()
    endif()
    list(TRANSFORM _dirs REPLACE
      "^/opt/python/cp[0-9]+-cp[0-9]+/lib/python[0-9.]+/site-packages/numpy/_?core/include$"
      "${_numpy_include}")
    list(TRANSFORM _dirs REPLACE "^/opt/python/cp[0-9]+-cp[0-9]+/include/python[0-9.]+$"
      "${_python_include}")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_dirs}")
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL _whisker_fix_wheel_include_dirs)
