# A project outside this one that finds the installed library: `find_package(bvhlab)` must work.
cmake_minimum_required(VERSION 3.24)
project(bvhlab_consumer LANGUAGES CXX)
find_package(bvhlab 0.1 REQUIRED)
add_executable(consumer ${CMAKE_CURRENT_LIST_DIR}/../../examples/quickstart.cpp)
target_link_libraries(consumer PRIVATE bvhlab::bvhlab)
