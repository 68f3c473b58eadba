# Build-time fixups for building ROS 2 packages against the ROS 2 wheels from
# PyPI installed in a Python venv (the venv itself is the ROS prefix: share/,
# lib/, include/ sit under sys.prefix).
#
# Used only by tools/build_interfaces.sh, through
#   cmake -DCMAKE_PROJECT_INCLUDE=<this file> ...
# so the package's own CMakeLists.txt stays a plain ament_cmake one that colcon
# builds unchanged on a regular ROS 2 install.
#
# What it corrects: the wheels' exported CMake targets
# (<pkg>::<pkg>__rosidl_generator_py) carry INTERFACE_INCLUDE_DIRECTORIES of
# the machine that built them (/opt/python/cp311-cp311/include/python3.11 and
# that machine's numpy include dir).  CMake refuses to generate with imported
# targets that name non-existent include directories.  At the end of the
# configure step (after every find_package() ran, before generation) each
# imported target's include list is rewritten: a missing Python include dir
# becomes this interpreter's one, a missing numpy include dir becomes this
# numpy's one, any other missing directory is dropped (and reported).

include_guard(GLOBAL)

if(CMAKE_VERSION VERSION_LESS "3.21")
  message(FATAL_ERROR "venv_fixups.cmake needs CMake >= 3.21 (IMPORTED_TARGETS, DEFER)")
endif()

if(NOT Python3_EXECUTABLE)
  message(FATAL_ERROR
    "venv_fixups.cmake: pass -DPython3_EXECUTABLE=<venv>/bin/python")
endif()

execute_process(
  COMMAND "${Python3_EXECUTABLE}" -c
    "import sysconfig, numpy; print(sysconfig.get_path('include')); print(numpy.get_include())"
  OUTPUT_VARIABLE _drgmm_fix_out
  RESULT_VARIABLE _drgmm_fix_rc
  OUTPUT_STRIP_TRAILING_WHITESPACE)
if(NOT _drgmm_fix_rc EQUAL 0)
  message(FATAL_ERROR
    "venv_fixups.cmake: '${Python3_EXECUTABLE}' could not report its include dirs (is numpy installed?)")
endif()
string(REPLACE "\n" ";" _drgmm_fix_out "${_drgmm_fix_out}")
list(GET _drgmm_fix_out 0 DRGMM_VENV_PYTHON_INCLUDE_DIR)
list(GET _drgmm_fix_out 1 DRGMM_VENV_NUMPY_INCLUDE_DIR)
if(NOT EXISTS "${DRGMM_VENV_PYTHON_INCLUDE_DIR}/Python.h")
  message(FATAL_ERROR
    "venv_fixups.cmake: no Python.h in ${DRGMM_VENV_PYTHON_INCLUDE_DIR} (install the Python headers)")
endif()
message(STATUS "venv fixups: Python include ${DRGMM_VENV_PYTHON_INCLUDE_DIR}")
message(STATUS "venv fixups: NumPy include  ${DRGMM_VENV_NUMPY_INCLUDE_DIR}")

function(_drgmm_venv_fix_directory dir)
  get_property(_targets DIRECTORY "${dir}" PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_incs ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _incs)
      continue()
    endif()
    set(_new "")
    set(_changed FALSE)
    foreach(_inc IN LISTS _incs)
      if(_inc MATCHES "\\$<" OR EXISTS "${_inc}")
        list(APPEND _new "${_inc}")
      elseif(_inc MATCHES "/include/python[0-9.]+m?$")
        list(APPEND _new "${DRGMM_VENV_PYTHON_INCLUDE_DIR}")
        set(_changed TRUE)
      elseif(_inc MATCHES "/numpy/(_core/|core/)?include$")
        list(APPEND _new "${DRGMM_VENV_NUMPY_INCLUDE_DIR}")
        set(_changed TRUE)
      else()
        message(STATUS "venv fixups: ${_t}: dropping missing include dir ${_inc}")
        set(_changed TRUE)
      endif()
    endforeach()
    if(_changed)
      list(REMOVE_DUPLICATES _new)
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
    endif()
  endforeach()
endfunction()

# Imported targets are directory-scoped, so this fixes the ones created in the
# top-level CMakeLists.txt (where an interface package calls find_package()).
# Run once, at the very end of that file.
cmake_language(DEFER DIRECTORY "${CMAKE_SOURCE_DIR}"
  CALL _drgmm_venv_fix_directory "${CMAKE_SOURCE_DIR}")
