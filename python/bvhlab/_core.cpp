// The thin layer between the C++ library and the Python package. Arrays come in already
// checked for shape and dtype by the Python side; outputs are arrays that Python allocated.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/unique_ptr.h>

#include <algorithm>
#include <cstring>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>

#include "bvhlab/archive.h"
#include "bvhlab/area.h"
#include "bvhlab/errors.h"
#include "bvhlab/build.h"
#include "bvhlab/mesh.h"
#include "bvhlab/names.h"
#include "bvhlab/paper.h"
#include "bvhlab/reference.h"
#include "bvhlab/scene.h"
#include "bvhlab/toplevel.h"
#include "bvhlab/triangle_bvh.h"
#include "bvhlab/version.h"
#include "bvhlab/visibility.h"

namespace nb = nanobind;
using namespace nb::literals;
using namespace bvhlab;

namespace {

template <class T, int... Dims>
using In = nb::ndarray<const T, nb::shape<Dims...>, nb::c_contig, nb::device::cpu>;
template <class T, int... Dims>
using Out = nb::ndarray<T, nb::shape<Dims...>, nb::c_contig, nb::device::cpu>;

Mesh as_mesh(const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces) {
    return {{reinterpret_cast<const Vec3*>(vertices.data()), vertices.shape(0)},
            {reinterpret_cast<const Face*>(faces.data()), faces.shape(0)}};
}

std::span<const Ray> as_rays(const In<float, -1, 8>& rays) {
    return {reinterpret_cast<const Ray*>(rays.data()), rays.shape(0)};
}

Mode as_mode(const std::string& mode) { return parse_name<Mode>(kModeNames, mode, "mode"); }

RayOrder as_order(const std::string& order) { return parse_name<RayOrder>(kRayOrderNames, order, "order"); }

template <std::size_t N>
nb::tuple names(const std::array<const char*, N>& list) {
    nb::list out;
    for (const char* name : list) out.append(name);
    return nb::tuple(out);
}

template <class E, std::size_t N>
void bind_enum(nb::module_& m, const char* name, const std::array<const char*, N>& list) {
    nb::enum_<E> e(m, name);
    for (std::size_t i = 0; i < N; ++i) e.value(list[i], E(i));
}

// out[i] = f(box i) for boxes given as (n, 3) arrays of corners, without the GIL.
template <class F>
void per_box(const In<float, -1, 3>& lo, const In<float, -1, 3>& hi, Out<double, -1>& out, const F& f) {
    const auto* l = reinterpret_cast<const Vec3*>(lo.data());
    const auto* h = reinterpret_cast<const Vec3*>(hi.data());
    nb::gil_scoped_release release;
    for (std::size_t i = 0; i < lo.shape(0); ++i) out.data()[i] = f(Aabb{l[i], h[i]});
}

// The columns of a per-node build record, in the order Construction.copy writes them.
constexpr std::array<const char*, 19> kRecordColumns = {
    "index", "depth", "leaf", "count", "lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "strategy",
    "orientations_tried", "axis", "bin", "split_cost", "p_father", "p_left", "p_right", "seconds"};
// The per-ray counters of Scene.trace, in the order it writes them.
constexpr std::array<const char*, 12> kSceneCounterColumns = {
    "area", "resolved_locally", "local_box_tests", "local_triangle_tests", "local_interior_visits",
    "local_leaf_visits", "fallback_box_tests", "fallback_triangle_tests", "fallback_interior_visits",
    "fallback_leaf_visits", "lookup_nodes", "lookup_tests"};
// An index cell's columns, in the order Scene.index_cells writes them.
constexpr std::array<const char*, 8> kIndexCellColumns = {"lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "listed",
                                                          "certain"};

template <class Array>
void check_rows(const Array& out, std::size_t n, const char* what) {
    if (out.shape(0) != n) throw std::invalid_argument(std::string(what) + " must have one row per ray");
}

// The four answer arrays of a batch (t, prim, u, v), one per ray each, as a HitSink.
HitSink as_sink(Out<float, -1>& t, Out<std::int32_t, -1>& prim, Out<float, -1>& u, Out<float, -1>& v,
                std::size_t n) {
    check_rows(t, n, "t");
    check_rows(prim, n, "prim");
    check_rows(u, n, "u");
    check_rows(v, n, "v");
    return {{t.data(), prim.data(), u.data(), v.data()}, n};
}

std::vector<std::array<double, 3>> as_rows(std::span<const DVec3> v) {
    std::vector<std::array<double, 3>> out;
    for (const DVec3& p : v) out.push_back({p.x, p.y, p.z});
    return out;
}

Aabb box_of(const In<float, 3>& lo, const In<float, 3>& hi) {
    return {{lo.data()[0], lo.data()[1], lo.data()[2]}, {hi.data()[0], hi.data()[1], hi.data()[2]}};
}

Vec3 vec(const std::array<float, 3>& a) { return {a[0], a[1], a[2]}; }

nb::bytes as_bytes(const std::string& s) { return nb::bytes(s.data(), s.size()); }

// A (k, 3) float32 array of the boxes' low (or high) corners, owned by Python.
nb::ndarray<nb::numpy, float, nb::shape<-1, 3>> corners(std::span<const Aabb> boxes, bool high) {
    auto* data = new float[boxes.size() * 3];
    for (std::size_t i = 0; i < boxes.size(); ++i) {
        const Vec3& v = high ? boxes[i].hi : boxes[i].lo;
        data[3 * i] = v.x, data[3 * i + 1] = v.y, data[3 * i + 2] = v.z;
    }
    nb::capsule owner(data, [](void* p) noexcept { delete[] static_cast<float*>(p); });
    return {data, {boxes.size(), 3}, owner};
}

// A Python function fn(lo, hi) -> (k,) float64 as the builder's probability (Heuristic::custom).
// It holds the GIL while it calls; a Python error becomes a ParameterError naming it.
BoxProbabilityFunction python_probability(nb::callable fn) {
    return [fn = std::move(fn)](std::span<const Aabb> boxes, std::span<double> out) {
        nb::gil_scoped_acquire acquire;
        try {
            const nb::object result = fn(corners(boxes, false), corners(boxes, true));
            const auto p = nb::cast<nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>>(result);
            if (p.shape(0) != boxes.size()) throw ParameterError("the probability function returned the wrong count");
            std::copy(p.data(), p.data() + boxes.size(), out.begin());
        } catch (const nb::python_error& e) {
            const std::string type = nb::cast<std::string>(nb::getattr(e.type(), "__name__"));
            throw ParameterError("the probability function raised " + type + ": " + nb::cast<std::string>(nb::str(e.value())));
        } catch (const nb::cast_error&) {
            throw ParameterError("the probability function must return a float64 array of one value per box");
        }
    };
}

// Keeps what the builder reports of each node, for Python's DataFrame.
struct Construction final : BuildObserver {
    std::vector<NodeInfo> nodes;
    void on_node(const NodeInfo& n) override { nodes.push_back(n); }
};

}  // namespace

namespace {

void bind_areas(nb::module_& m) {
    nb::class_<InfluenceArea>(m, "InfluenceArea")
        .def(
            "probability",
            [](const InfluenceArea& a, const In<float, -1, 3>& lo, const In<float, -1, 3>& hi, Out<double, -1> out) {
                per_box(lo, hi, out, [&](const Aabb& box) { return a.probability(box); });
            },
            "lo"_a, "hi"_a, "out"_a)
        .def(
            "projected_polygon",
            [](const InfluenceArea& a, const In<float, 3>& lo, const In<float, 3>& hi, bool culled) {
                std::vector<std::array<double, 2>> out;
                for (const Point2& p : a.projected_polygon(box_of(lo, hi), culled)) out.push_back({p.x, p.y});
                return out;
            },
            "lo"_a, "hi"_a, "culled"_a)
        .def(
            "measure",
            [](const InfluenceArea& a, const std::vector<std::array<double, 2>>& poly) {
                Polygon p;
                for (const auto& q : poly) p.push_back({q[0], q[1]});
                return a.measure(p);
            },
            "polygon"_a)
        .def(
            "contains",
            [](const InfluenceArea& a, const In<float, -1, 3>& points, double slack, Out<bool, -1> out) {
                const auto* p = reinterpret_cast<const Vec3*>(points.data());
                for (std::size_t i = 0; i < points.shape(0); ++i) out.data()[i] = a.contains(p[i], slack);
            },
            "points"_a, "slack"_a, "out"_a)
        .def(
            "covers",
            [](const InfluenceArea& a, const In<float, -1, 8>& rays, double cos_tolerance, double tolerance,
               Out<bool, -1> out) {
                const auto r = as_rays(rays);
                for (std::size_t i = 0; i < r.size(); ++i)
                    out.data()[i] = a.covers(r[i], length_in_double(r[i].dir), cos_tolerance, tolerance);
            },
            "rays"_a, "cos_tolerance"_a, "tolerance"_a, "out"_a)
        .def(
            "direction_at",
            [](const InfluenceArea& a, const In<float, -1, 3>& points, Out<float, -1, 3> out) {
                const auto* p = reinterpret_cast<const Vec3*>(points.data());
                auto* o = reinterpret_cast<Vec3*>(out.data());
                for (std::size_t i = 0; i < points.shape(0); ++i) o[i] = a.direction_at(p[i]);
            },
            "points"_a, "out"_a)
        .def(
            "meets_box", [](const InfluenceArea& a, const In<float, 3>& lo, const In<float, 3>& hi) {
                return a.meets(box_of(lo, hi));
            },
            "lo"_a, "hi"_a)
        .def(
            "meets",
            [](const InfluenceArea& a, const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces,
               Out<bool, -1> out) {
                const Mesh mesh = as_mesh(vertices, faces);
                mesh.validate();
                nb::gil_scoped_release release;
                for (std::size_t f = 0; f < mesh.faces.size(); ++f) out.data()[f] = a.meets(mesh.triangle(f));
            },
            "vertices"_a, "faces"_a, "out"_a)
        .def_prop_ro("corners", [](const InfluenceArea& a) { return as_rows(a.corners()); })
        .def_prop_ro("planes",
                     [](const InfluenceArea& a) {
                         std::vector<std::array<double, 4>> out;
                         for (const HalfSpace& h : a.planes()) out.push_back({h.normal.x, h.normal.y, h.normal.z, h.offset});
                         return out;
                     })
        .def_prop_ro("frame",
                     [](const InfluenceArea& a) {
                         const Frame& f = a.frame();
                         return as_rows(std::array<DVec3, 4>{f.origin, f.right, f.up, f.forward});
                     })
        .def(
            "overlap",
            [](const InfluenceArea& a, const In<float, -1, 3>& lo_a, const In<float, -1, 3>& hi_a,
               const In<float, -1, 3>& lo_b, const In<float, -1, 3>& hi_b, bool culled, Out<double, -1> out) {
                const auto* la = reinterpret_cast<const Vec3*>(lo_a.data());
                const auto* ha = reinterpret_cast<const Vec3*>(hi_a.data());
                const auto* lb = reinterpret_cast<const Vec3*>(lo_b.data());
                const auto* hb = reinterpret_cast<const Vec3*>(hi_b.data());
                nb::gil_scoped_release release;
                for (std::size_t i = 0; i < lo_a.shape(0); ++i)
                    out.data()[i] = a.overlap({la[i], ha[i]}, {lb[i], hb[i]}, culled);
            },
            "lo_a"_a, "hi_a"_a, "lo_b"_a, "hi_b"_a, "culled"_a, "out"_a)
        .def_prop_ro("half_width", &InfluenceArea::half_width)
        .def_prop_ro("half_height", &InfluenceArea::half_height);

    nb::class_<PlaneArea, InfluenceArea>(m, "PlaneArea")
        .def(
            "__init__",
            [](PlaneArea* self, std::array<float, 3> center, std::array<float, 3> direction, float width, float height,
               float depth, std::array<float, 3> up) {
                new (self) PlaneArea(vec(center), vec(direction), width, height, depth, vec(up));
            },
            "center"_a, "direction"_a, "width"_a, "height"_a, "depth"_a, "up"_a)
        .def_prop_ro("depth", &PlaneArea::depth);

    nb::class_<PointArea, InfluenceArea>(m, "PointArea")
        .def(
            "__init__",
            [](PointArea* self, std::array<float, 3> eye, std::array<float, 3> direction, float fov_h, float fov_v,
               float near, float far, std::array<float, 3> up, const std::string& distribution) {
                new (self) PointArea(vec(eye), vec(direction), fov_h, fov_v, near, far, vec(up),
                                     parse_distribution(distribution));
            },
            "eye"_a, "direction"_a, "fov_h"_a, "fov_v"_a, "near"_a, "far"_a, "up"_a, "distribution"_a)
        .def_prop_ro("near", &PointArea::near)
        .def_prop_ro("far", &PointArea::far)
        .def_prop_ro("fov_h", &PointArea::fov_h)
        .def_prop_ro("fov_v", &PointArea::fov_v);
}

// An area's visibility over its window (visibility.h): its rays, depths and weights as numpy
// arrays the caller allocates, and P_reach of many boxes.
void bind_visibility(nb::module_& m) {
    nb::class_<Visibility>(m, "Visibility")
        .def(
            "__init__",
            [](Visibility* self, const InfluenceArea& area, const TriangleBvh& bvh, int resolution, int threads) {
                nb::gil_scoped_release release;
                new (self) Visibility(area, bvh, resolution, threads);
            },
            "area"_a, "bvh"_a, "resolution"_a, "threads"_a, nb::keep_alive<1, 2>())
        .def(
            "__init__",
            [](Visibility* self, const InfluenceArea& area, const In<float, -1, 3>& vertices,
               const In<std::uint32_t, -1, 3>& faces, int resolution, int threads) {
                const Mesh mesh = as_mesh(vertices, faces);
                nb::gil_scoped_release release;
                new (self) Visibility(area, mesh, resolution, threads);
            },
            "area"_a, "vertices"_a, "faces"_a, "resolution"_a, "threads"_a, nb::keep_alive<1, 2>())
        .def_prop_ro("resolution", &Visibility::resolution)
        .def("depth", [](const Visibility& v, Out<float, -1> out) { std::ranges::copy(v.depth(), out.data()); }, "out"_a)
        .def("weight", [](const Visibility& v, Out<double, -1> out) { std::ranges::copy(v.weight(), out.data()); },
             "out"_a)
        .def("rays", [](const Visibility& v, Out<float, -1, 8> out) {
                const std::vector<Ray> rays = v.rays();
                std::memcpy(out.data(), rays.data(), rays.size() * sizeof(Ray));
            }, "out"_a)
        .def(
            "reach",
            [](const Visibility& v, const In<float, -1, 3>& lo, const In<float, -1, 3>& hi, Out<double, -1> out) {
                per_box(lo, hi, out, [&](const Aabb& box) { return v.reach(box); });
            },
            "lo"_a, "hi"_a, "out"_a);
}

}  // namespace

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

    bind_enum<Heuristic>(m, "Heuristic", kHeuristicNames);
    bind_enum<Orientation>(m, "Orientation", kOrientationNames);
    bind_enum<Quality>(m, "Quality", kQualityNames);

    // Every build parameter by its name (the paper's), listed in BUILD_PARAMETERS as it is bound.
    nb::class_<BuildParams> params(m, "BuildParams");
    nb::list parameter_names;
    const auto field = [&](const char* name, auto member) {
        params.def_rw(name, member);
        parameter_names.append(name);
    };
    const auto property = [&](const char* name, auto get, auto set) {
        params.def_prop_rw(name, get, set);
        parameter_names.append(name);
    };
    params.def(nb::init<>())
        .def_rw("heuristic", &BuildParams::heuristic)
        .def_rw("orientation", &BuildParams::orientation)
        .def_prop_ro_static("default_width", [](nb::handle) { return BuildParams::kDefaultWidth; })
        .def_static("preset", &BuildParams::preset, "quality"_a)
        .def("validate", &BuildParams::validate);
    field("bins", &BuildParams::bins);
    field("max_triangles_per_leaf", &BuildParams::max_triangles_per_leaf);
    field("max_leaf_size", &BuildParams::max_leaf_size);
    field("always_split", &BuildParams::always_split);
    field("max_leaf_cost", &BuildParams::max_leaf_cost);
    field("max_leaf_area", &BuildParams::max_leaf_area);
    field("max_leaf_hit_probability", &BuildParams::max_leaf_hit_probability);
    field("max_levels", &BuildParams::max_levels);
    field("max_non_fallback_levels", &BuildParams::max_non_fallback_levels);
    field("split_plane_quality_threshold", &BuildParams::split_plane_quality_threshold);
    field("acceptable_children_father_hit_probability_ratio",
          &BuildParams::acceptable_children_father_hit_probability_ratio);
    field("excellent_children_father_hit_probability_ratio",
          &BuildParams::excellent_children_father_hit_probability_ratio);
    field("sah_weight", &BuildParams::sah_weight);
    field("paper_probability", &BuildParams::paper_probability);
    field("paper_splits", &BuildParams::paper_splits);
    field("paper_root_orientation", &BuildParams::paper_root_orientation);
    field("paper_fallback_axis", &BuildParams::paper_fallback_axis);
    field("paper_planes", &BuildParams::paper_planes);
    field("spatial_splits", &BuildParams::spatial_splits);
    field("spatial_alpha", &BuildParams::spatial_alpha);
    field("reference_budget", &BuildParams::reference_budget);
    field("optimize", &BuildParams::optimize);
    property(
        "c_box", [](const BuildParams& p) { return p.costs.c_box; }, [](BuildParams& p, float v) { p.costs.c_box = v; });
    property(
        "c_tri", [](const BuildParams& p) { return p.costs.c_tri; }, [](BuildParams& p, float v) { p.costs.c_tri = v; });
    field("parallel_threshold", &BuildParams::parallel_threshold);
    field("width", &BuildParams::width);
    property(
        "collapse_node_cost", [](const BuildParams& p) { return p.collapse.node_cost; },
        [](BuildParams& p, double v) { p.collapse.node_cost = v; });
    property(
        "collapse_leaf_size", [](const BuildParams& p) { return p.collapse.max_leaf_size; },
        [](BuildParams& p, int v) { p.collapse.max_leaf_size = v; });
    m.attr("BUILD_PARAMETERS") = nb::tuple(parameter_names);

    nb::class_<Construction>(m, "Construction")
        .def(nb::init<>())
        .def_prop_ro("size", [](const Construction& c) { return c.nodes.size(); })
        .def(
            "copy",
            [](const Construction& c, Out<double, -1, int(kRecordColumns.size())> out) {
                if (out.shape(0) != c.nodes.size()) throw std::invalid_argument("copy: wrong size");
                for (std::size_t i = 0; i < c.nodes.size(); ++i) {
                    const NodeInfo& n = c.nodes[i];
                    const double row[kRecordColumns.size()] = {double(n.index), double(n.depth), double(n.leaf), double(n.count),
                                            n.bounds.lo.x, n.bounds.lo.y, n.bounds.lo.z, n.bounds.hi.x, n.bounds.hi.y,
                                            n.bounds.hi.z, double(n.strategy), double(n.orientations_tried),
                                            double(n.axis), double(n.bin), n.split_cost, n.p_father, n.p_left,
                                            n.p_right, n.seconds};
                    std::copy(std::begin(row), std::end(row), out.data() + kRecordColumns.size() * i);
                }
            },
            "out"_a)
        .def(
            "restore",
            [](Construction& c, const In<double, -1, int(kRecordColumns.size())>& rows) {
                c.nodes.resize(rows.shape(0));
                for (std::size_t i = 0; i < c.nodes.size(); ++i) {
                    const double* r = rows.data() + kRecordColumns.size() * i;
                    NodeInfo& n = c.nodes[i];
                    n.index = std::uint32_t(r[0]);
                    n.depth = int(r[1]);
                    n.leaf = r[2] != 0;
                    n.count = std::uint32_t(r[3]);
                    n.bounds = {{float(r[4]), float(r[5]), float(r[6])}, {float(r[7]), float(r[8]), float(r[9])}};
                    n.strategy = SplitStrategy(std::uint8_t(r[10]));
                    n.orientations_tried = int(r[11]);
                    n.axis = int(r[12]);
                    n.bin = int(r[13]);
                    n.split_cost = r[14];
                    n.p_father = r[15];
                    n.p_left = r[16];
                    n.p_right = r[17];
                    n.seconds = r[18];
                }
            },
            "rows"_a, "The records of a saved build, as copy wrote them.");

    nb::class_<TriangleBvh>(m, "TriangleBvh")
        .def(
            "__init__",
            [](TriangleBvh* self, const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces,
               const BuildParams& params, int threads, const InfluenceArea* area, Construction* record,
               std::optional<In<std::uint32_t, -1>> subset, std::optional<nb::callable> probability,
               const Visibility* visibility) {
                const Mesh mesh = as_mesh(vertices, faces);
                std::optional<std::span<const std::uint32_t>> faces_subset;
                if (subset) faces_subset = std::span<const std::uint32_t>{subset->data(), subset->shape(0)};
                // Made and dropped with the GIL held (it holds a Python object). An area's
                // visibility gives P_reach in the core, box by box, without Python.
                BoxProbabilityFunction custom = probability ? python_probability(*probability) : nullptr;
                if (visibility)
                    custom = [visibility](std::span<const Aabb> boxes, std::span<double> out) {
                        for (std::size_t i = 0; i < boxes.size(); ++i) out[i] = visibility->reach(boxes[i]);
                    };
                nb::gil_scoped_release release;
                new (self) TriangleBvh(mesh, params, threads, area, record, faces_subset, custom ? &custom : nullptr);
            },
            "vertices"_a, "faces"_a, "params"_a, "threads"_a, "area"_a.none(), "record"_a.none(), "subset"_a.none(),
            "probability"_a.none() = nb::none(), "visibility"_a.none() = nb::none())
        .def("save", [](const TriangleBvh& b) { return as_bytes(b.save()); })
        .def_static(
            "load",
            [](const In<std::uint8_t, -1>& data, const std::string& source) {
                const std::string_view file(reinterpret_cast<const char*>(data.data()), data.shape(0));
                nb::gil_scoped_release release;
                return TriangleBvh::load(file, source);
            },
            "data"_a, "source"_a)
        .def(
            "reach_cost",
            [](const TriangleBvh& b, const Visibility& v, float c_box, float c_tri, bool binary) {
                nb::gil_scoped_release release;
                const auto p = [&](const Aabb& box) { return v.reach(box); };
                return binary ? b.bvh().predicted_cost({c_box, c_tri}, p) : b.predicted_cost({c_box, c_tri}, p);
            },
            "visibility"_a, "c_box"_a, "c_tri"_a, "binary"_a)
        .def(
            "pah_cost",
            [](const TriangleBvh& b, const InfluenceArea& area, float c_box, float c_tri, bool binary) {
                const auto p = [&](const Aabb& box) { return area.probability(box); };
                return binary ? b.bvh().predicted_cost({c_box, c_tri}, p) : b.predicted_cost({c_box, c_tri}, p);
            },
            "area"_a, "c_box"_a, "c_tri"_a, "binary"_a)
        .def(
            "paper_cost",
            [](const TriangleBvh& b, const InfluenceArea* area, float c_box, float c_tri, bool paper_p, bool root_test) {
                // The binary tree's estimate with the original's P or the exact one, with or
                // without the root's own box test (the original counted none). The original
                // clamped each P to 1, which none exceeds.
                if (b.bvh().empty()) return 0.0;
                const CostConstants costs{c_box, c_tri};
                const double root_term = root_test ? 0.0 : double(c_box);  // times P(root)
                if (!area) return b.bvh().sah_cost(costs) - root_term;
                const auto p = [&](const Aabb& box) {
                    return paper_p ? paper_probability(*area, box) : area->probability(box);
                };
                return b.bvh().predicted_cost(costs, p) - root_term * p(b.bvh().nodes[0].bounds());
            },
            "area"_a.none(), "c_box"_a, "c_tri"_a, "paper_probability"_a, "root_test"_a)
        .def(
            "function_cost",
            [](const TriangleBvh& b, nb::callable fn, float c_box, float c_tri, bool binary) {
                const BoxProbabilityFunction probability = python_probability(std::move(fn));
                const auto p = [&](const Aabb& box) {
                    double out = 0;
                    probability({&box, 1}, {&out, 1});
                    return out;
                };
                return binary ? b.bvh().predicted_cost({c_box, c_tri}, p) : b.predicted_cost({c_box, c_tri}, p);
            },
            "probability"_a, "c_box"_a, "c_tri"_a, "binary"_a)
        .def_prop_ro("node_count", [](const TriangleBvh& b) { return b.bvh().node_count(); })
        .def_prop_ro("leaf_count", [](const TriangleBvh& b) { return b.bvh().leaf_count(); })
        .def_prop_ro("depth", [](const TriangleBvh& b) { return b.bvh().depth(); })
        .def_prop_ro("triangle_count", &TriangleBvh::triangle_count)
        .def_prop_ro("reference_count", &TriangleBvh::reference_count)
        .def_prop_ro("width", &TriangleBvh::width)
        .def_prop_ro("traced_node_count", &TriangleBvh::traced_node_count)
        .def_prop_ro("traced_leaf_count", &TriangleBvh::traced_leaf_count)
        .def_prop_ro("timings",
                     [](const TriangleBvh& b) {
                         const BuildTimings& t = b.timings();
                         return std::array<double, 4>{t.prepare, t.tree, t.reorder, t.collapse};
                     })
        .def_prop_ro("memory_bytes", &TriangleBvh::memory_bytes)
        .def_prop_ro("node_storage", [](const TriangleBvh& b) { return b.bvh().nodes.size(); })
        .def(
            "sah_cost",
            [](const TriangleBvh& b, float c_box, float c_tri, bool binary) {
                return binary ? b.bvh().sah_cost({c_box, c_tri}) : b.sah_cost({c_box, c_tri});
            },
            "c_box"_a, "c_tri"_a, "binary"_a)
        .def(
            "copy_nodes",
            [](const TriangleBvh& b, Out<float, -1, 8> out) {
                if (out.shape(0) != b.bvh().nodes.size()) throw std::invalid_argument("copy_nodes: wrong size");
                std::memcpy(out.data(), b.bvh().nodes.data(), b.bvh().nodes.size() * sizeof(Node));
            },
            "out"_a)
        .def(
            "copy_prim_ids",
            [](const TriangleBvh& b, Out<std::uint32_t, -1> out) {
                if (out.shape(0) != b.bvh().prim_ids.size()) throw std::invalid_argument("copy_prim_ids: wrong size");
                std::memcpy(out.data(), b.bvh().prim_ids.data(), b.bvh().prim_ids.size() * sizeof(std::uint32_t));
            },
            "out"_a)
        .def(
            "intersect",
            [](const TriangleBvh& b, const In<float, -1, 8>& rays, const std::string& mode, Out<float, -1> t,
               Out<std::int32_t, -1> prim, Out<float, -1> u, Out<float, -1> v,
               std::optional<Out<std::uint32_t, -1, 4>> stats, std::optional<Out<std::uint32_t, -1>> counts,
               int threads, const std::string& order) {
                const auto r = as_rays(rays);
                const HitSink hits = as_sink(t, prim, u, v, r.size());
                const RayOrder ro = as_order(order);
                std::span<TraversalStats> s;
                std::span<std::uint32_t> c;
                if (stats) {
                    check_rows(*stats, r.size(), "stats");
                    s = {reinterpret_cast<TraversalStats*>(stats->data()), r.size()};
                }
                if (counts) {
                    check_rows(*counts, r.size(), "counts");
                    c = {counts->data(), r.size()};
                }
                const Mode md = as_mode(mode);
                nb::gil_scoped_release release;
                b.intersect(r, md, hits, s, c, threads, ro);
            },
            "rays"_a, "mode"_a, "t"_a, "prim"_a, "u"_a, "v"_a, "stats"_a.none(), "counts"_a.none(), "threads"_a = 0,
            "order"_a = "caller")
        .def(
            "brute_force_all_hits_stats",
            [](const TriangleBvh& b, const In<float, -1, 8>& rays, Out<std::uint32_t, -1, 4> stats) {
                const auto r = as_rays(rays);
                check_rows(stats, r.size(), "stats");
                validate_rays(r);
                auto* out = reinterpret_cast<TraversalStats*>(stats.data());
                nb::gil_scoped_release release;
                for (std::size_t i = 0; i < r.size(); ++i) out[i] = brute_force_all_hits_stats(b, r[i]);
            },
            "rays"_a, "stats"_a);

    nb::class_<Scene>(m, "Scene")
        .def(
            "__init__",
            [](Scene* self, const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces,
               const std::vector<const InfluenceArea*>& areas, const BuildParams& local, const BuildParams& global,
               const std::string& index, int max_depth, int resolution, double affinity_deg, bool compat_paper,
               bool paper_octree, bool local_closest, int visibility_resolution, int threads,
               const std::vector<Construction*>& records) {
                SceneParams p;
                p.local_closest = local_closest;
                p.visibility_resolution = visibility_resolution;
                p.local = local;
                p.global = global;
                p.index = parse_index_kind(index);
                p.index_params.max_depth = max_depth;
                p.index_params.resolution = resolution;
                p.affinity_deg = affinity_deg;
                p.compat_paper = compat_paper;
                p.paper_octree = paper_octree;
                const Mesh mesh = as_mesh(vertices, faces);
                const std::vector<BuildObserver*> observers(records.begin(), records.end());
                nb::gil_scoped_release release;
                new (self) Scene(mesh, areas, p, threads, observers);
            },
            "vertices"_a, "faces"_a, "areas"_a, "local"_a, "global_"_a, "index"_a, "max_depth"_a, "resolution"_a,
            "affinity_deg"_a, "compat_paper"_a, "paper_octree"_a, "local_closest"_a, "visibility_resolution"_a,
            "threads"_a, "records"_a)
        .def("save", [](const Scene& s) { return as_bytes(s.save()); })
        .def_static(
            "load",
            [](const In<std::uint8_t, -1>& data, const std::vector<const InfluenceArea*>& areas,
               const std::string& source) {
                const std::string_view file(reinterpret_cast<const char*>(data.data()), data.shape(0));
                nb::gil_scoped_release release;
                return Scene::load(file, areas, source);
            },
            "data"_a, "areas"_a, "source"_a)
        .def(
            "local",
            [](const Scene& s, std::size_t i) {
                if (i >= s.area_count())
                    throw nb::index_error(("area " + std::to_string(i) + " out of range: the scene has " +
                                           std::to_string(s.area_count()) + " area(s)")
                                              .c_str());
                return s.local(i);
            },
            "area"_a,
            nb::rv_policy::reference_internal)
        .def(
            "global_bvh", [](const Scene& s) { return &s.global(); }, nb::rv_policy::reference_internal)
        .def("index_cells",
             [](const Scene& s) {
                 const std::vector<IndexCell> cells = s.index().cells();
                 std::vector<std::array<float, 8>> out;
                 out.reserve(cells.size());
                 for (const IndexCell& c : cells)
                     out.push_back({c.box.lo.x, c.box.lo.y, c.box.lo.z, c.box.hi.x, c.box.hi.y, c.box.hi.z,
                                    float(c.listed), float(c.certain)});
                 return out;
             })
        .def(
            "trace",
            [](const Scene& scene, const In<float, -1, 8>& rays, const std::string& mode, Out<float, -1> t,
               Out<std::int32_t, -1> prim, Out<float, -1> u, Out<float, -1> v,
               std::optional<Out<std::int32_t, -1, int(kSceneCounterColumns.size())>> stats, std::optional<Out<std::uint32_t, -1, 4>> global_stats,
               int threads, const std::string& order) {
                const auto r = as_rays(rays);
                const HitSink hits = as_sink(t, prim, u, v, r.size());
                const Mode md = as_mode(mode);
                const RayOrder ro = as_order(order);
                std::vector<SceneRayStats> s(stats ? r.size() : 0);
                std::span<TraversalStats> g;
                if (stats) check_rows(*stats, r.size(), "stats");
                if (global_stats) {
                    check_rows(*global_stats, r.size(), "global stats");
                    g = {reinterpret_cast<TraversalStats*>(global_stats->data()), r.size()};
                }
                {
                    nb::gil_scoped_release release;
                    scene.trace(r, md, hits, s, g, threads, ro);
                }
                for (std::size_t i = 0; i < s.size(); ++i) {
                    const SceneRayStats& x = s[i];
                    const std::int32_t row[kSceneCounterColumns.size()] = {x.area, x.resolved_locally, std::int32_t(x.local.box_tests),
                                                  std::int32_t(x.local.triangle_tests), std::int32_t(x.local.interior_visits),
                                                  std::int32_t(x.local.leaf_visits), std::int32_t(x.fallback.box_tests),
                                                  std::int32_t(x.fallback.triangle_tests),
                                                  std::int32_t(x.fallback.interior_visits),
                                                  std::int32_t(x.fallback.leaf_visits),
                                                  std::int32_t(x.lookup.nodes_visited), std::int32_t(x.lookup.volume_tests)};
                    std::copy(std::begin(row), std::end(row), stats->data() + kSceneCounterColumns.size() * i);
                }
            },
            "rays"_a, "mode"_a, "t"_a, "prim"_a, "u"_a, "v"_a, "stats"_a.none(), "global_stats"_a.none(), "threads"_a,
            "order"_a = "coherent")
        .def(
            "lookup",
            [](const Scene& scene, const In<float, -1, 3>& points) {
                const auto* p = reinterpret_cast<const Vec3*>(points.data());
                std::vector<std::vector<std::uint32_t>> out(points.shape(0));
                std::vector<std::array<std::uint32_t, 2>> cost(points.shape(0));
                for (std::size_t i = 0; i < out.size(); ++i) {
                    LookupStats st;
                    out[i].resize(scene.area_count());
                    out[i].resize(scene.index().lookup(p[i], out[i].data(), st));
                    cost[i] = {st.nodes_visited, st.volume_tests};
                }
                return std::make_tuple(out, cost);
            },
            "points"_a)
        .def(
            "affine_area",
            [](const Scene& scene, const In<float, -1, 8>& rays, Out<std::int32_t, -1> out) {
                const auto r = as_rays(rays);
                for (std::size_t i = 0; i < r.size(); ++i) {
                    LookupStats st;
                    out.data()[i] = scene.affine_area(r[i], st);
                }
            },
            "rays"_a, "out"_a)
        .def_prop_ro("index_stats",
                     [](const Scene& s) {
                         const IndexStats st = s.index().stats();
                         return std::array<std::size_t, 3>{st.nodes, st.leaves, st.bytes};
                     })
        .def_prop_ro("global_memory_bytes", [](const Scene& s) { return s.global().memory_bytes(); })
        .def_prop_ro("tolerance", &Scene::tolerance);

    m.def(
        "write_file",
        [](const std::string& header, const std::vector<nb::bytes>& parts) {
            ArchiveWriter out(ArchiveKind::python);
            std::size_t total = header.size() + 24;
            for (const nb::bytes& p : parts) total += p.size() + 16;
            out.reserve(total);
            out.blob(header);
            out.value(std::uint64_t(parts.size()));
            for (const nb::bytes& p : parts) out.blob({p.c_str(), p.size()});
            return as_bytes(out.finish());
        },
        "header"_a, "parts"_a, "A saved file of the Python package: its header (JSON) and its parts.");
    m.def(
        "read_file",
        [](const nb::bytes& data, const std::string& source) {
            ArchiveReader in({data.c_str(), data.size()}, ArchiveKind::python, source);
            const std::string header(in.blob("header"));
            const auto count = in.value<std::uint64_t>("part count");
            std::vector<std::array<std::size_t, 2>> spans;  // (offset, size) in `data`, 8-byte aligned
            for (std::uint64_t i = 0; i < count; ++i) {
                const std::string_view part = in.blob("part");
                spans.push_back({std::size_t(part.data() - data.c_str()), part.size()});
            }
            in.finish();
            return std::make_tuple(header, spans);
        },
        "data"_a, "source"_a,
        "The header of a file write_file made and where its parts lie in it; SavedFileError if it is not one.");

    m.def(
        "morton_order",
        [](const In<float, -1, 8>& rays, Out<std::uint32_t, -1> order) {
            const auto r = as_rays(rays);
            check_rows(order, r.size(), "order");
            nb::gil_scoped_release release;
            const std::vector<std::uint32_t> o = morton_order(r);
            std::copy(o.begin(), o.end(), order.data());
        },
        "rays"_a, "order"_a, "The Morton order of a batch by origin and direction (ray_order.h).");

    m.def(
        "brute_force_intersect",
        [](const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces, const In<float, -1, 8>& rays,
           const std::string& mode, Out<float, -1> t, Out<std::int32_t, -1> prim, Out<float, -1> u,
           Out<float, -1> v, Out<std::uint32_t, -1> counts) {
            const Mesh mesh = as_mesh(vertices, faces);
            mesh.validate();
            const auto r = as_rays(rays);
            validate_rays(r);
            const HitSink hits = as_sink(t, prim, u, v, r.size());
            check_rows(counts, r.size(), "counts");
            const Mode md = as_mode(mode);
            nb::gil_scoped_release release;
            for (std::size_t i = 0; i < r.size(); ++i)
                hits(i, brute_force_intersect(mesh, r[i], md, &counts.data()[i]));
        },
        "vertices"_a, "faces"_a, "rays"_a, "mode"_a, "t"_a, "prim"_a, "u"_a, "v"_a, "counts"_a,
        "Reference answers: every triangle tested, in input order.");
}
