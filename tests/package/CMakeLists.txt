# A user's project: finds quadnav as a package and builds against it.
cmake_minimum_required(VERSION 3.21)
project(quadnav_package_consumer LANGUAGES CXX)
find_package(quadnav 0.1 REQUIRED)
add_executable(package_consumer main.cpp)
target_link_libraries(package_consumer PRIVATE quadnav::quadnav)
