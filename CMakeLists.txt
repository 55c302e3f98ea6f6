cmake_minimum_required(VERSION 3.21)  # PROJECT_IS_TOP_LEVEL
project(quadnav VERSION 0.1.0 DESCRIPTION "Header-only localisation toolkit for quadruped robots"
        LANGUAGES CXX)

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

option(QUADNAV_BUILD_TESTS "Build the test suite" ${PROJECT_IS_TOP_LEVEL})
option(QUADNAV_BUILD_EXAMPLES "Build the desktop CLI and the Jetson example" ${PROJECT_IS_TOP_LEVEL})
option(QUADNAV_BUILD_BENCH "Build the Google Benchmark programs" OFF)
option(QUADNAV_INSTALL "Generate install rules" ${PROJECT_IS_TOP_LEVEL})
option(QUADNAV_WERROR "Treat warnings as errors on quadnav's own targets" OFF)
option(QUADNAV_FORCE_SCALAR "Compile every kernel with its scalar backend only" OFF)
option(QUADNAV_NATIVE "Compile tests, examples and benchmarks with -march=native (native builds)" OFF)
option(QUADNAV_FUZZ "Build the libFuzzer targets of tests/fuzz (clang only)" OFF)
set(QUADNAV_SANITIZE "" CACHE STRING "Sanitizers for quadnav's own targets, e.g. address,undefined")

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
list(APPEND CMAKE_MODULE_PATH ${PROJECT_SOURCE_DIR}/cmake)
include(quadnavFindOpenCV)
quadnav_find_opencv(core features2d)

# ---- the library: header-only, INTERFACE -------------------------------------------------------
add_library(quadnav INTERFACE)
add_library(quadnav::quadnav ALIAS quadnav)
target_include_directories(quadnav INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(quadnav INTERFACE cxx_std_17)
target_link_libraries(quadnav INTERFACE Eigen3::Eigen opencv_core opencv_features2d)
if(QUADNAV_FORCE_SCALAR)
  target_compile_definitions(quadnav INTERFACE QUADNAV_FORCE_SCALAR=1)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

# Flags for quadnav's own executables (never on the INTERFACE target).
add_library(quadnav_project_options INTERFACE)
target_compile_options(quadnav_project_options INTERFACE
  -Wall -Wextra -Wpedantic -Wconversion -Wsign-conversion -Wshadow -Wcast-align
  -Wdouble-promotion -Wold-style-cast -Wnon-virtual-dtor)
if(QUADNAV_WERROR)
  target_compile_options(quadnav_project_options INTERFACE -Werror)
endif()
# GCC 12 reports false -Wmaybe-uninitialized inside Eigen's AVX-512 kernels (fixed-size LDLT
# solves, copies of structs with Eigen members) once -march=native enables AVX-512; the warning
# names Eigen's internals, not quadnav's code. Clang and other GCC versions keep the warning.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  target_compile_options(quadnav_project_options INTERFACE -Wno-maybe-uninitialized)
endif()
if(QUADNAV_NATIVE AND NOT CMAKE_CROSSCOMPILING)
  target_compile_options(quadnav_project_options INTERFACE -march=native)
endif()
if(QUADNAV_SANITIZE)
  target_compile_options(quadnav_project_options INTERFACE -fsanitize=${QUADNAV_SANITIZE}
                         -fno-omit-frame-pointer)
  target_link_options(quadnav_project_options INTERFACE -fsanitize=${QUADNAV_SANITIZE})
  if(QUADNAV_SANITIZE MATCHES "undefined")
    # a UBSan report fails the test instead of printing and going on
    target_compile_options(quadnav_project_options INTERFACE -fno-sanitize-recover=undefined)
  endif()
endif()

if(QUADNAV_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(QUADNAV_BUILD_EXAMPLES)
  add_subdirectory(examples/desktop)
  add_subdirectory(examples/jetson)
endif()
if(QUADNAV_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(QUADNAV_FUZZ)
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    enable_testing()
    add_subdirectory(tests/fuzz)
  else()
    message(WARNING "QUADNAV_FUZZ needs clang (libFuzzer); the fuzz targets are not added")
  endif()
endif()

# ---- install and package config -----------------------------------------------------------------
set(QUADNAV_CMAKE_DIR ${CMAKE_INSTALL_DATADIR}/quadnav/cmake)
configure_package_config_file(cmake/quadnavConfig.cmake.in
  ${PROJECT_BINARY_DIR}/quadnavConfig.cmake INSTALL_DESTINATION ${QUADNAV_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/quadnavConfigVersion.cmake
  COMPATIBILITY SameMajorVersion ARCH_INDEPENDENT)
configure_file(cmake/quadnavFindOpenCV.cmake ${PROJECT_BINARY_DIR}/quadnavFindOpenCV.cmake COPYONLY)
install(TARGETS quadnav EXPORT quadnavTargets)
# The build tree is a package too: find_package(quadnav) with quadnav_DIR=<build>.
export(EXPORT quadnavTargets NAMESPACE quadnav:: FILE ${PROJECT_BINARY_DIR}/quadnavTargets.cmake)
if(QUADNAV_INSTALL)
  install(DIRECTORY include/quadnav TYPE INCLUDE)
  install(EXPORT quadnavTargets NAMESPACE quadnav:: DESTINATION ${QUADNAV_CMAKE_DIR})
  install(FILES ${PROJECT_BINARY_DIR}/quadnavConfig.cmake
                ${PROJECT_BINARY_DIR}/quadnavConfigVersion.cmake
                cmake/quadnavFindOpenCV.cmake DESTINATION ${QUADNAV_CMAKE_DIR})
endif()
