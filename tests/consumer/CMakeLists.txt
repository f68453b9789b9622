# A project outside this one that finds the installed library: `find_package(bvhlab)` must work,
# for the static and the shared library alike.
cmake_minimum_required(VERSION 3.24)
project(bvhlab_consumer LANGUAGES CXX)
find_package(bvhlab 0.2 REQUIRED)
add_executable(consumer ${CMAKE_CURRENT_LIST_DIR}/../../examples/quickstart.cpp)
target_link_libraries(consumer PRIVATE bvhlab::bvhlab)
add_executable(consumer_spheres ${CMAKE_CURRENT_LIST_DIR}/../../examples/spheres.cpp)
target_link_libraries(consumer_spheres PRIVATE bvhlab::bvhlab)
add_executable(consumer_version version.cpp)
target_link_libraries(consumer_version PRIVATE bvhlab::bvhlab)
