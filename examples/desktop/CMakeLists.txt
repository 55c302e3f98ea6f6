# The quadnav CLI: main.cpp plus one cmd_<name>.cpp per subcommand (each registers itself).
quadnav_find_opencv(imgcodecs imgproc)
file(GLOB QUADNAV_CLI_COMMANDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(quadnav_cli main.cpp ${QUADNAV_CLI_COMMANDS})
set_target_properties(quadnav_cli PROPERTIES OUTPUT_NAME quadnav)
target_include_directories(quadnav_cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(quadnav_cli PRIVATE quadnav::quadnav opencv_imgcodecs opencv_imgproc
                      quadnav_project_options)
find_package(Threads REQUIRED)
target_link_libraries(quadnav_cli PRIVATE Threads::Threads)
