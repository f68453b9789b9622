find_package(embree 3 REQUIRED)
add_executable(bvhlab_vs_embree vs_embree.cpp)
target_link_libraries(bvhlab_vs_embree PRIVATE bvhlab embree)
