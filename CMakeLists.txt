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

option(BVHLAB_NATIVE "Compile the C++ library for the instruction set of this machine (-march=native; the Python package: BVHLAB_PYTHON_ISAS)" ON)
option(BVHLAB_WERROR "Treat warnings as errors" OFF)
option(BVHLAB_SHARED "Build libbvhlab as a shared library (default: static)" OFF)
option(BVHLAB_BUILD_TESTS "Build the GoogleTest suite (off when bvhlab is another project's dependency)"
       ${PROJECT_IS_TOP_LEVEL})
option(BVHLAB_BUILD_BENCH "Build the benchmark against Embree 3" OFF)
option(BVHLAB_BUILD_FUZZ "Build the libFuzzer targets (clang; with BVHLAB_SANITIZE=address,undefined,fuzzer-no-link)" OFF)
option(BVHLAB_NODE_TIMINGS "Time every node of every build (NodeInfo::seconds); costs nothing when off" OFF)
set(BVHLAB_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")

find_package(TBB REQUIRED)

set(BVHLAB_SOURCES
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
  src/query_build.cpp
  src/ray_space.cpp
  src/reinsert.cpp
  src/save.cpp
  src/scene.cpp
  src/scratch.cpp
  src/toplevel.cpp
  src/triangle_bvh.cpp
  src/visibility.cpp
  src/wide_bvh.cpp)
configure_file(cmake/version.h.in ${CMAKE_CURRENT_BINARY_DIR}/include/bvhlab/version.h @ONLY)

# The library as `target`, compiled for the instruction set `march` (-march=<march>; empty: the
# compiler's default, the baseline of the target architecture).
function(bvhlab_add_library target type march)
  add_library(${target} ${type} ${BVHLAB_SOURCES})
  target_include_directories(${target} PUBLIC
    $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
    $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}/include>
    $<INSTALL_INTERFACE:include>)
  target_link_libraries(${target} PUBLIC TBB::tbb)
  target_compile_features(${target} PUBLIC cxx_std_20)
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  target_compile_options(${target} PRIVATE -Wall -Wextra $<$<BOOL:${BVHLAB_WERROR}>:-Werror>)
  # The watertight triangle test relies on float products rounded on their own (intersect.h):
  # no contraction into fused multiply-adds, in the library and wherever its headers are used.
  # Wide lanes are passed in registers only within inlined code, so the vector ABI note is noise.
  target_compile_options(${target} PUBLIC -ffp-contract=off -Wno-psabi)
  if(BVHLAB_NODE_TIMINGS)
    target_compile_definitions(${target} PRIVATE BVHLAB_NODE_TIMINGS)
  endif()
  if(march)
    target_compile_options(${target} PUBLIC $<BUILD_INTERFACE:-march=${march}>)
  endif()
  if(BVHLAB_SANITIZE)
    target_compile_options(${target} PUBLIC -fsanitize=${BVHLAB_SANITIZE} -fno-omit-frame-pointer
                           -fno-sanitize-recover=all)
    target_link_options(${target} PUBLIC -fsanitize=${BVHLAB_SANITIZE})
  endif()
endfunction()

if(BVHLAB_SHARED)
  set(BVHLAB_LIBRARY_TYPE SHARED)
else()
  set(BVHLAB_LIBRARY_TYPE STATIC)
endif()
if(BVHLAB_NATIVE)
  set(BVHLAB_MARCH native)
else()
  set(BVHLAB_MARCH "")
endif()
# The C++ library, for one instruction set: this machine's, or the baseline. The Python package
# builds its own copies instead, one an instruction set (below).
if(NOT SKBUILD)
  bvhlab_add_library(bvhlab ${BVHLAB_LIBRARY_TYPE} "${BVHLAB_MARCH}")
  set_target_properties(bvhlab PROPERTIES VERSION ${PROJECT_VERSION}
                        SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR})
  add_library(bvhlab::bvhlab ALIAS bvhlab)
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
  # One compiled core an instruction set, each with its own copy of the library; at import the
  # package loads the best one this CPU runs (python/bvhlab/isa.py, docs/isa.md). `native`
  # alone builds one core for this machine (quicker to build, for this machine only).
  if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
    set(BVHLAB_DEFAULT_ISAS "x86-64;x86-64-v3;x86-64-v4")
  else()
    set(BVHLAB_DEFAULT_ISAS "generic")
  endif()
  set(BVHLAB_PYTHON_ISAS "${BVHLAB_DEFAULT_ISAS}" CACHE STRING
      "Instruction sets the Python package carries a core for (x86-64, x86-64-v2, -v3, -v4; generic; native)")
  set(BVHLAB_BINDINGS python/bindings/module.cpp python/bindings/areas.cpp python/bindings/visibility.cpp
      python/bindings/build.cpp python/bindings/bvh.cpp python/bindings/scene.cpp python/bindings/files.cpp)
  set(BVHLAB_KNOWN_ISAS x86-64 x86-64-v2 x86-64-v3 x86-64-v4 generic native)
  foreach(isa IN LISTS BVHLAB_PYTHON_ISAS)
    if(NOT isa IN_LIST BVHLAB_KNOWN_ISAS)
      message(FATAL_ERROR "BVHLAB_PYTHON_ISAS: unknown instruction set '${isa}' (one of ${BVHLAB_KNOWN_ISAS})")
    endif()
    string(REPLACE "-" "_" id "${isa}")
    if(isa STREQUAL "generic")
      set(march "")
    else()
      set(march "${isa}")
    endif()
    bvhlab_add_library(bvhlab_${id} STATIC "${march}")
    nanobind_add_module(_core_${id} NB_STATIC ${BVHLAB_BINDINGS})
    target_compile_definitions(_core_${id} PRIVATE BVHLAB_CORE_MODULE=_core_${id} BVHLAB_ISA="${isa}")
    target_link_libraries(_core_${id} PRIVATE bvhlab_${id})
    install(TARGETS _core_${id} LIBRARY DESTINATION bvhlab)
  endforeach()
  # What this CPU runs, asked of the CPU by code any x86-64 runs.
  nanobind_add_module(_cpu NB_STATIC python/bindings/cpu.cpp)
  install(TARGETS _cpu LIBRARY DESTINATION bvhlab)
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
