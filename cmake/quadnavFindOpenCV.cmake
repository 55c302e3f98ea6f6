# quadnav_find_opencv(<component>...)
#
# Makes the imported targets opencv_<component> (the names OpenCV's own package config uses).
# Uses OpenCVConfig.cmake when one is installed; otherwise (Debian ships it only in the
# all-modules libopencv-dev, and a lean Jetson or cross sysroot often lacks it) finds the headers
# and the libraries of just the components asked for.
macro(quadnav_find_opencv)
  set(_qn_cv_components ${ARGN})
  find_package(OpenCV QUIET CONFIG COMPONENTS ${_qn_cv_components})
  if(NOT OpenCV_FOUND)
    find_path(QUADNAV_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4)
    if(NOT QUADNAV_OPENCV_INCLUDE_DIR)
      message(FATAL_ERROR "quadnav: OpenCV headers not found (Debian: libopencv-core-dev)")
    endif()
    foreach(_qn_c IN ITEMS ${_qn_cv_components})
      if(NOT TARGET opencv_${_qn_c})
        find_library(QUADNAV_OPENCV_${_qn_c}_LIBRARY opencv_${_qn_c})
        if(NOT QUADNAV_OPENCV_${_qn_c}_LIBRARY)
          message(FATAL_ERROR "quadnav: OpenCV module ${_qn_c} not found (Debian: libopencv-${_qn_c}-dev)")
        endif()
        add_library(opencv_${_qn_c} UNKNOWN IMPORTED)
        set_target_properties(opencv_${_qn_c} PROPERTIES
          IMPORTED_LOCATION "${QUADNAV_OPENCV_${_qn_c}_LIBRARY}"
          INTERFACE_INCLUDE_DIRECTORIES "${QUADNAV_OPENCV_INCLUDE_DIR}")
      endif()
    endforeach()
  endif()
endmacro()
