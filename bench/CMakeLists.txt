# Google Benchmark programs, one per module: bench/bench_<module>.cpp -> build/bin/bench_<module>.
# Each reports ratios against baselines run in the same binary (OpenCV, a naive version).
# Run with --benchmark_format=json (see bench/RESULTS.md for the recorded figures).
find_package(benchmark REQUIRED)
find_package(Threads REQUIRED)
quadnav_find_opencv(imgcodecs imgproc)
file(GLOB QUADNAV_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src IN LISTS QUADNAV_BENCH_SOURCES)
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE quadnav::quadnav benchmark::benchmark opencv_imgcodecs
                        opencv_imgproc Threads::Threads quadnav_project_options)
  target_compile_definitions(${name} PRIVATE
    QUADNAV_TEST_DATA_DIR="${PROJECT_SOURCE_DIR}/tests/data"
    QUADNAV_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data"
    QUADNAV_OPENCV_DOC_DATA_DIR="/usr/share/doc/opencv-doc/examples/data")
endforeach()

# The soak: a long simulated patrol through the fusion filter (a plain main; see bench/RESULTS.md).
add_executable(soak ${CMAKE_CURRENT_SOURCE_DIR}/soak.cpp)
target_link_libraries(soak PRIVATE quadnav::quadnav quadnav_project_options)
