cmake_minimum_required(VERSION 3.24)
# The one place the version is written: version.h, the package's find_package version and the
# Python package's version (pyproject.toml reads it from this line) all come from here.
project(bvhlab VERSION 0.2.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(BVHLAB_NATIVE "Compile for the instruction set of this machine (-march=native)" ON)
option(BVHLAB_WERROR "Treat warnings as errors" OFF)
option(BVHLAB_SHARED "Build libbvhlab as a shared library (default: static)" OFF)
option(BVHLAB_BUILD_TESTS "Build the GoogleTest suite (off when bvhlab is another project's dependency)"
       ${PROJECT_IS_TOP_LEVEL})
option(BVHLAB_BUILD_BENCH "Build the benchmark against Embree 3" OFF)
option(BVHLAB_BUILD_FUZZ "Build the libFuzzer targets (clang; with BVHLAB_SANITIZE=address,undefined,fuzzer-no-link)" OFF)
option(BVHLAB_NODE_TIMINGS "Time every node of every build (NodeInfo::seconds); costs nothing when off" OFF)
set(BVHLAB_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")

find_package(TBB REQUIRED)

if(BVHLAB_SHARED)
  set(BVHLAB_LIBRARY_TYPE SHARED)
else()
  set(BVHLAB_LIBRARY_TYPE STATIC)
endif()
add_library(bvhlab ${BVHLAB_LIBRARY_TYPE}
  src/archive.cpp
  src/area.cpp
  src/build.cpp
  src/clip.cpp
  src/bvh.cpp
  src/collapse.cpp
  src/mesh.cpp
  src/paper_build.cpp
  src/paper_octree.cpp
  src/packet_trace.cpp
  src/paper_probability.cpp
  src/polygon.cpp
  src/ray_order.cpp
  src/reference.cpp
  src/reinsert.cpp
  src/save.cpp
  src/scene.cpp
  src/toplevel.cpp
  src/triangle_bvh.cpp
  src/visibility.cpp
  src/wide_bvh.cpp)
add_library(bvhlab::bvhlab ALIAS bvhlab)
configure_file(cmake/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/bvhlab/version.h @ONLY)
target_include_directories(bvhlab PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
  $<INSTALL_INTERFACE:include>)
set_target_properties(bvhlab PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
target_link_libraries(bvhlab PUBLIC TBB::tbb)
target_compile_features(bvhlab PUBLIC cxx_std_20)
set_target_properties(bvhlab PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(bvhlab PRIVATE -Wall -Wextra $<$<BOOL:${BVHLAB_WERROR}>:-Werror>)
# The watertight triangle test relies on float products rounded on their own (intersect.h):
# no contraction into fused multiply-adds, in the library and wherever its headers are used.
# Wide lanes are passed in registers only within inlined code, so the vector ABI note is noise.
target_compile_options(bvhlab PUBLIC -ffp-contract=off -Wno-psabi)
if(BVHLAB_NODE_TIMINGS)
  target_compile_definitions(bvhlab PRIVATE BVHLAB_NODE_TIMINGS)
endif()
if(BVHLAB_NATIVE)
  target_compile_options(bvhlab PUBLIC $<BUILD_INTERFACE:-march=native>)
endif()
if(BVHLAB_SANITIZE)
  target_compile_options(bvhlab PUBLIC -fsanitize=${BVHLAB_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  target_link_options(bvhlab PUBLIC -fsanitize=${BVHLAB_SANITIZE})
endif()

if(BVHLAB_BUILD_TESTS)
  find_package(GTest QUIET)
  if(GTest_FOUND)
    enable_testing()
    add_subdirectory(tests/cpp)
  else()
    message(WARNING "GoogleTest not found: the C++ tests are not built (install libgtest-dev, or -DBVHLAB_BUILD_TESTS=OFF)")
  endif()
endif()

if(BVHLAB_BUILD_BENCH)
  add_subdirectory(bench)
endif()

if(BVHLAB_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

if(SKBUILD)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(nanobind CONFIG REQUIRED)
  nanobind_add_module(_core NB_STATIC python/bvhlab/_core.cpp)
  target_link_libraries(_core PRIVATE bvhlab)
  install(TARGETS _core LIBRARY DESTINATION bvhlab)
  # The web viewer's page, when it has been built (`make viewer`: npm ci and vite build).
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/viewer/dist/index.html)
    install(DIRECTORY viewer/dist/ DESTINATION bvhlab/viewer)
  else()
    message(WARNING "viewer/dist is not built: `bvhlab view` will not work (run `make viewer` first)")
  endif()
else()
  include(GNUInstallDirs)
  include(CMakePackageConfigHelpers)
  install(TARGETS bvhlab EXPORT bvhlabTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(DIRECTORY include/bvhlab DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/include/bvhlab/version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/bvhlab)
  install(EXPORT bvhlabTargets NAMESPACE bvhlab:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bvhlab)
  configure_package_config_file(cmake/bvhlabConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/bvhlabConfig.cmake
    INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bvhlab)
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/bvhlabConfigVersion.cmake
    COMPATIBILITY SameMajorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/bvhlabConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/bvhlabConfigVersion.cmake
    DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/bvhlab)
endif()
