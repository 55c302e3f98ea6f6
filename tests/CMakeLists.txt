# One doctest binary per test file (better fault isolation under qemu), found by glob so that each
# module's folder is self-contained. A file opts into extras with marker comments in its first
# lines:
#   // quadnav-test: scalar-twin   also build it with QUADNAV_FORCE_SCALAR=1
#   // quadnav-test: imgcodecs     link OpenCV imgcodecs/imgproc (reads PNG/JPEG real-data fixtures)
#   // quadnav-test: labels=slow   ctest labels (comma separated)
find_package(doctest REQUIRED)
quadnav_find_opencv(imgcodecs imgproc)

add_library(quadnav_test_main STATIC test_main.cpp)
target_link_libraries(quadnav_test_main PUBLIC quadnav::quadnav doctest::doctest
                      quadnav_project_options)
target_include_directories(quadnav_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})

# Where the shipped fixtures and the optional larger data live.
set(QUADNAV_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Optional larger real data set (tests that need it skip without it; the same-named environment variable overrides it)")
set(QUADNAV_OPENCV_DOC_DATA_DIR "/usr/share/doc/opencv-doc/examples/data" CACHE PATH
    "Debian opencv-doc sample images")
# A test binary whose cases all passed but at least one stopped early for missing optional data
# (QUADNAV_REQUIRE_DATA) exits with this code; ctest then reports it "Not Run (Skipped)".
set(QUADNAV_TEST_SKIP_EXIT_CODE 77)
target_compile_definitions(quadnav_test_main PUBLIC
  QUADNAV_TEST_SKIP_EXIT_CODE=${QUADNAV_TEST_SKIP_EXIT_CODE}
  QUADNAV_ENABLE_ASSERTS=1
  QUADNAV_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data"
  QUADNAV_SHARED_DATA_DIR="${QUADNAV_SHARED_DATA_DIR}"
  QUADNAV_OPENCV_DOC_DATA_DIR="${QUADNAV_OPENCV_DOC_DATA_DIR}")

function(quadnav_add_test_binary name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE quadnav_test_main)
  file(STRINGS ${source} _markers LIMIT_COUNT 8 REGEX "quadnav-test:")
  if(_markers MATCHES "imgcodecs")
    target_link_libraries(${name} PRIVATE opencv_imgcodecs opencv_imgproc)
  endif()
  set(_labels "")
  if(_markers MATCHES "labels=([a-z,_]+)")
    string(REPLACE "," ";" _labels "${CMAKE_MATCH_1}")
  endif()
  add_test(NAME ${name} COMMAND ${name})
  set_tests_properties(${name} PROPERTIES LABELS "${_labels};${ARGN}" TIMEOUT 1200
                       SKIP_RETURN_CODE ${QUADNAV_TEST_SKIP_EXIT_CODE})
  set(_qn_last_markers "${_markers}" PARENT_SCOPE)
endfunction()

file(GLOB QUADNAV_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*/test_*.cpp)
foreach(src IN LISTS QUADNAV_TEST_SOURCES)
  get_filename_component(mod ${src} DIRECTORY)
  get_filename_component(mod ${mod} NAME)
  get_filename_component(stem ${src} NAME_WE)
  set(name ${mod}_${stem})
  quadnav_add_test_binary(${name} ${src})
  if(_qn_last_markers MATCHES "scalar-twin" AND NOT QUADNAV_FORCE_SCALAR)
    quadnav_add_test_binary(${name}_forced_scalar ${src} forced_scalar)
    target_compile_definitions(${name}_forced_scalar PRIVATE QUADNAV_FORCE_SCALAR=1)
  endif()
endforeach()

# An ORB-SLAM2-shaped consumer of the drop-in (tests/orbslam2: Frame's two extraction threads
# and its reads of mvImagePyramid), compiled the way ORB-SLAM2's CMakeLists.txt compiles its
# sources: -Wall -O3 -march=native, with -std=c++17 in place of its -std=c++11, plus -Werror;
# quadnav's headers on a plain -I path (as ORB-SLAM2's include_directories would put them) and
# none of quadnav's own warning options.
if(NOT CMAKE_CROSSCOMPILING AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  find_package(Threads REQUIRED)
  add_executable(features_orbslam2_consumer orbslam2/consumer.cpp)
  target_include_directories(features_orbslam2_consumer PRIVATE
    ${CMAKE_CURRENT_SOURCE_DIR}/orbslam2/include ${PROJECT_SOURCE_DIR}/include)
  target_compile_options(features_orbslam2_consumer PRIVATE -Wall -O3 -march=native -std=c++17 -Werror)
  target_compile_definitions(features_orbslam2_consumer PRIVATE
    QUADNAV_TEST_DATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/data")
  target_link_libraries(features_orbslam2_consumer PRIVATE opencv_core opencv_features2d
                        opencv_imgcodecs Threads::Threads)
  add_test(NAME features_orbslam2_consumer COMMAND features_orbslam2_consumer)
  set_tests_properties(features_orbslam2_consumer PROPERTIES LABELS "package")
endif()

# Every public header compiles on its own, with -fno-exceptions and the strict warnings.
# Native builds only: the cross build compiles the same code (and every NEON path) through the
# tests, and one TU per header costs minutes on a 2-core machine.
if(NOT CMAKE_CROSSCOMPILING)
file(GLOB_RECURSE QUADNAV_PUBLIC_HEADERS CONFIGURE_DEPENDS
     RELATIVE ${PROJECT_SOURCE_DIR}/include ${PROJECT_SOURCE_DIR}/include/quadnav/*.hpp)
set(_syntax_sources "")
foreach(h IN LISTS QUADNAV_PUBLIC_HEADERS)
  string(MAKE_C_IDENTIFIER ${h} _id)
  set(_tu ${CMAKE_CURRENT_BINARY_DIR}/syntax_check/${_id}.cpp)
  file(CONFIGURE OUTPUT ${_tu} CONTENT "#include \"${h}\"\n#include \"${h}\"  // include guard\n")
  list(APPEND _syntax_sources ${_tu})
endforeach()
add_library(quadnav_header_check OBJECT ${_syntax_sources})
target_link_libraries(quadnav_header_check PRIVATE quadnav::quadnav quadnav_project_options)
target_compile_options(quadnav_header_check PRIVATE -fno-exceptions)
endif()

# Package consumers: the build tree through find_package(quadnav), like a user's project would.
if(NOT CMAKE_CROSSCOMPILING)
  add_test(NAME package_consumer_build_tree
    COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test
            ${CMAKE_CURRENT_SOURCE_DIR}/package ${CMAKE_CURRENT_BINARY_DIR}/package_consumer
            --build-generator ${CMAKE_GENERATOR}
            --build-options -Dquadnav_DIR=${PROJECT_BINARY_DIR}
            --test-command package_consumer)
  set_tests_properties(package_consumer_build_tree PROPERTIES LABELS "package")
endif()
add_subdirectory(compile_fail)
