// The Python module: the library's errors as Python exceptions, its names and constants, and the
// parts the other binding files bind (bindings.h).
#include "bindings.h"

using namespace bvhlab;
using namespace bvhlab::bindings;

// CMake builds this module once an instruction set, named for it (_core_x86_64_v3, ...).
#if !defined(BVHLAB_CORE_MODULE) || !defined(BVHLAB_ISA)
#error "BVHLAB_CORE_MODULE and BVHLAB_ISA name the module and its instruction set (CMakeLists.txt)"
#endif
#define BVHLAB_NB_MODULE(name, module) NB_MODULE(name, module)

BVHLAB_NB_MODULE(BVHLAB_CORE_MODULE, m) {
    m.doc() = "bvhlab C++ core, compiled for " BVHLAB_ISA;
    m.attr("ISA") = BVHLAB_ISA;
    // One Python class per kind of bad input (errors.h), each a ValueError.
    nb::exception<MeshError>(m, "MeshError", PyExc_ValueError);
    nb::exception<RayError>(m, "RayError", PyExc_ValueError);
    nb::exception<ParameterError>(m, "ParameterError", PyExc_ValueError);
    nb::exception<AreaError>(m, "AreaError", PyExc_ValueError);
    nb::exception<ArchiveError>(m, "SavedFileError", PyExc_ValueError);
    m.attr("VERSION") = BVHLAB_VERSION;
    m.attr("MODES") = names(kModeNames);
    m.attr("ORDERS") = names(kRayOrderNames);
    m.attr("HEURISTICS") = names(kHeuristicNames);
    m.attr("ORIENTATIONS") = names(kOrientationNames);
    m.attr("STRATEGIES") = names(kSplitStrategyNames);
    m.attr("QUALITIES") = names(kQualityNames);
    m.attr("DISTRIBUTIONS") = names(kDistributionNames);
    m.attr("INDEX_KINDS") = names(kIndexKindNames);
    m.attr("INDEX_MAX_DEPTH") = IndexParams::kMaxDepth;
    m.attr("SCENE_TOLERANCE") = Scene::kTolerance;
    m.attr("INDEX_MAX_RESOLUTION") = IndexParams::kMaxResolution;
    m.attr("RECORD_COLUMNS") = names(kRecordColumns);
    m.attr("SCENE_COUNTER_COLUMNS") = names(kSceneCounterColumns);
    m.attr("INDEX_CELL_COLUMNS") = names(kIndexCellColumns);
    // The binary node's layout, as a numpy dtype description: (name, format, offset), itemsize.
    m.attr("NODE_FIELDS") = nb::make_tuple(nb::make_tuple("lo", "3f4", offsetof(Node, lo)),
                                           nb::make_tuple("first", "u4", offsetof(Node, first)),
                                           nb::make_tuple("hi", "3f4", offsetof(Node, hi)),
                                           nb::make_tuple("count", "u4", offsetof(Node, count)));
    m.attr("NODE_SIZE") = sizeof(Node);
    m.attr("FILE_FORMAT_VERSION") = kArchiveVersion;
    bind_areas(m);
    bind_visibility(m);
    bind_build(m);
    bind_bvh(m);
    bind_scene(m);
    bind_files(m);
}
