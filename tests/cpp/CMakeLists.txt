add_executable(bvhlab_tests
  test_intersect.cpp
  test_build.cpp
  test_traverse.cpp
  test_mesh.cpp
  test_area.cpp
  test_scene.cpp
  test_wide.cpp
  test_ray_order.cpp
  test_save.cpp
  test_paper.cpp
  test_visibility.cpp
  test_packet.cpp
  test_ray_space.cpp
  test_scratch.cpp)
target_link_libraries(bvhlab_tests PRIVATE bvhlab GTest::gtest_main)
# test_scratch.cpp tests an internal header of the library's
target_include_directories(bvhlab_tests PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_options(bvhlab_tests PRIVATE -Wall -Wextra $<$<BOOL:${BVHLAB_WERROR}>:-Werror>)
include(GoogleTest)
gtest_discover_tests(bvhlab_tests)

# The README's C++ example, built and run as a test.
add_executable(bvhlab_example ${PROJECT_SOURCE_DIR}/examples/quickstart.cpp)
target_link_libraries(bvhlab_example PRIVATE bvhlab)
add_test(NAME readme_cpp_example COMMAND bvhlab_example)
set_tests_properties(readme_cpp_example PROPERTIES PASS_REGULAR_EXPRESSION "hit triangle 1 at t = 1")

# The user-geometry example (spheres through build + traverse), built and run as a test.
add_executable(bvhlab_spheres ${PROJECT_SOURCE_DIR}/examples/spheres.cpp)
target_link_libraries(bvhlab_spheres PRIVATE bvhlab)
add_test(NAME spheres_example COMMAND bvhlab_spheres)
set_tests_properties(spheres_example PROPERTIES PASS_REGULAR_EXPRESSION "20000 rays, [0-9]+ hit a sphere, 0 differ")
