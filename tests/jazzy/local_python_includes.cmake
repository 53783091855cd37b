# CMAKE_PROJECT_INCLUDE hook for building balancebot_msgs against the ROS 2 Jazzy PyPI wheels.
#
# The wheels' exported targets (share/*/cmake/*__rosidl_generator_pyExport.cmake) name the
# include folders of the machine that built the wheels (/opt/python/cp311-cp311/include/python3.11
# and that Python's numpy), which do not exist here, so CMake's generate step stops with
# "Imported target ... includes non-existent path". This hook leaves the installed wheels alone
# and, once the project's CMakeLists.txt has been read (every find_package done), points those
# imported targets at this machine's folders:
#   BALANCEBOT_PYTHON_INCLUDE  the Python headers (sysconfig's "include")
#   BALANCEBOT_NUMPY_INCLUDE   numpy.get_include() of the Python that runs the generators
# (tests/jazzy/build_msgs.sh passes both).

foreach(_var BALANCEBOT_PYTHON_INCLUDE BALANCEBOT_NUMPY_INCLUDE)
  if(NOT DEFINED ${_var} OR NOT IS_DIRECTORY "${${_var}}")
    message(FATAL_ERROR "${_var} must name an existing folder (got '${${_var}}')")
  endif()
endforeach()

function(balancebot_point_wheel_targets_at_local_python)
  get_property(_targets DIRECTORY "${CMAKE_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_rewritten 0)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/[^/]+/include/python[0-9.]+$")
        list(APPEND _new "${BALANCEBOT_PYTHON_INCLUDE}")
        set(_changed TRUE)
      elseif(_dir MATCHES "^/opt/python/.*/numpy/(_core/)?include$")
        list(APPEND _new "${BALANCEBOT_NUMPY_INCLUDE}")
        set(_changed TRUE)
      elseif(_dir MATCHES "^/opt/python/")
        message(FATAL_ERROR "${_target}: unexpected wheel-builder include folder ${_dir}")
      else()
        list(APPEND _new "${_dir}")
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
      math(EXPR _rewritten "${_rewritten} + 1")
    endif()
  endforeach()
  message(STATUS "balancebot: ${_rewritten} wheel targets pointed at ${BALANCEBOT_PYTHON_INCLUDE} and ${BALANCEBOT_NUMPY_INCLUDE}")
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}" CALL balancebot_point_wheel_targets_at_local_python)
