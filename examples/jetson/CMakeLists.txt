# The firmware-style Jetson example (docs/jetson.md): a fixed-rate 20 Hz loop over camera and
# IMU sources (V4L2 on Linux, or a recorded EuRoC-format folder), enhance -> stereo ORB -> the
# caller's SLAM/VO -> fuse -> track, with per-stage latency statistics.
quadnav_find_opencv(imgcodecs imgproc)
find_package(Threads REQUIRED)
add_executable(quadnav_jetson main.cpp)
target_include_directories(quadnav_jetson PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# imgcodecs decodes the replay source's PNG frames only.
target_link_libraries(quadnav_jetson PRIVATE quadnav::quadnav opencv_imgcodecs opencv_imgproc
                      Threads::Threads quadnav_project_options)

if(QUADNAV_BUILD_TESTS)
  # Runs the loop on the shipped EuRoC replay (natively, and under qemu-aarch64 in a cross build,
  # through CMAKE_CROSSCOMPILING_EMULATOR). It must process every frame without a pipeline error
  # and without a heap allocation after warm-up (the estimator's start, in the 19th frame,
  # included); the program's exit status says so.
  add_test(NAME jetson_replay_euroc_mini
           COMMAND quadnav_jetson --replay ${PROJECT_SOURCE_DIR}/tests/data/euroc/V1_01_easy_mini
                   --frames 20)
  set_tests_properties(jetson_replay_euroc_mini PROPERTIES LABELS "example" TIMEOUT 900
    PASS_REGULAR_EXPRESSION
    "frames 20, .*fusion [(]error-state EKF[)]: starts 1, .*heap allocations in the pipeline after the first frame: 0[\r\n]+  pipeline errors: 0")
  # A malformed camera index: the error names the file and the line, and the run stops.
  add_test(NAME jetson_replay_malformed_index
           COMMAND quadnav_jetson --replay ${PROJECT_SOURCE_DIR}/tests/data/euroc/malformed_index)
  set_tests_properties(jetson_replay_malformed_index PROPERTIES LABELS "example"
    PASS_REGULAR_EXPRESSION "error: [^\n]*malformed_index/mav0/cam0/data.csv:3:")
  add_test(NAME jetson_rejects_bad_arguments COMMAND quadnav_jetson --frames)
  set_tests_properties(jetson_rejects_bad_arguments PROPERTIES LABELS "example" WILL_FAIL TRUE)
endif()
