// What the binding files share (python/bindings/*.cpp, one Python module, _core_<ISA>): the array
// types, conversions from arrays to the library's types, and one declaration a part of the module.
// Arrays come in already checked for shape and dtype by the Python side; outputs are arrays that
// Python allocated.
#pragma once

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
#include "bvhlab/query_build.h"
#include "bvhlab/reference.h"
#include "bvhlab/scene.h"
#include "bvhlab/toplevel.h"
#include "bvhlab/triangle_bvh.h"
#include "bvhlab/version.h"
#include "bvhlab/visibility.h"

namespace bvhlab::bindings {

namespace nb = nanobind;
using namespace nb::literals;

template <class T, int... Dims>
using In = nb::ndarray<const T, nb::shape<Dims...>, nb::c_contig, nb::device::cpu>;
template <class T, int... Dims>
using Out = nb::ndarray<T, nb::shape<Dims...>, nb::c_contig, nb::device::cpu>;

inline Mesh as_mesh(const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces) {
    return {{reinterpret_cast<const Vec3*>(vertices.data()), vertices.shape(0)},
            {reinterpret_cast<const Face*>(faces.data()), faces.shape(0)}};
}

inline std::span<const Ray> as_rays(const In<float, -1, 8>& rays) {
    return {reinterpret_cast<const Ray*>(rays.data()), rays.shape(0)};
}

inline Mode as_mode(const std::string& mode) { return parse_name<Mode>(kModeNames, mode, "mode"); }

inline RayOrder as_order(const std::string& order) { return parse_name<RayOrder>(kRayOrderNames, order, "order"); }

template <std::size_t N>
inline nb::tuple names(const std::array<const char*, N>& list) {
    nb::list out;
    for (const char* name : list) out.append(name);
    return nb::tuple(out);
}

template <class E, std::size_t N>
inline void bind_enum(nb::module_& m, const char* name, const std::array<const char*, N>& list) {
    nb::enum_<E> e(m, name);
    for (std::size_t i = 0; i < N; ++i) e.value(list[i], E(i));
}

// out[i] = f(box i) for boxes given as (n, 3) arrays of corners, without the GIL.
template <class F>
inline void per_box(const In<float, -1, 3>& lo, const In<float, -1, 3>& hi, Out<double, -1>& out, const F& f) {
    const auto* l = reinterpret_cast<const Vec3*>(lo.data());
    const auto* h = reinterpret_cast<const Vec3*>(hi.data());
    nb::gil_scoped_release release;
    for (std::size_t i = 0; i < lo.shape(0); ++i) out.data()[i] = f(Aabb{l[i], h[i]});
}

// The columns of a per-node build record, in the order Construction.copy writes them.
inline constexpr std::array<const char*, 19> kRecordColumns = {
    "index", "depth", "leaf", "count", "lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "strategy",
    "orientations_tried", "axis", "bin", "split_cost", "p_father", "p_left", "p_right", "seconds"};
// The per-ray counters of Scene.trace, in the order it writes them.
inline constexpr std::array<const char*, 12> kSceneCounterColumns = {
    "area", "resolved_locally", "local_box_tests", "local_triangle_tests", "local_interior_visits",
    "local_leaf_visits", "fallback_box_tests", "fallback_triangle_tests", "fallback_interior_visits",
    "fallback_leaf_visits", "lookup_nodes", "lookup_tests"};
// An index cell's columns, in the order Scene.index_cells writes them.
inline constexpr std::array<const char*, 8> kIndexCellColumns = {"lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "listed",
                                                          "certain"};

template <class Array>
inline void check_rows(const Array& out, std::size_t n, const char* what) {
    if (out.shape(0) != n) throw std::invalid_argument(std::string(what) + " must have one row per ray");
}

// The four answer arrays of a batch (t, prim, u, v), one per ray each, as a HitSink.
inline HitSink as_sink(Out<float, -1>& t, Out<std::int32_t, -1>& prim, Out<float, -1>& u, Out<float, -1>& v,
                std::size_t n) {
    check_rows(t, n, "t");
    check_rows(prim, n, "prim");
    check_rows(u, n, "u");
    check_rows(v, n, "v");
    return {{t.data(), prim.data(), u.data(), v.data()}, n};
}

inline std::vector<std::array<double, 3>> as_rows(std::span<const DVec3> v) {
    std::vector<std::array<double, 3>> out;
    for (const DVec3& p : v) out.push_back({p.x, p.y, p.z});
    return out;
}

inline Aabb box_of(const In<float, 3>& lo, const In<float, 3>& hi) {
    return {{lo.data()[0], lo.data()[1], lo.data()[2]}, {hi.data()[0], hi.data()[1], hi.data()[2]}};
}

inline Vec3 vec(const std::array<float, 3>& a) { return {a[0], a[1], a[2]}; }

inline nb::bytes as_bytes(const std::string& s) { return nb::bytes(s.data(), s.size()); }

// A (k, 3) float32 array of the boxes' low (or high) corners, owned by Python.
inline nb::ndarray<nb::numpy, float, nb::shape<-1, 3>> corners(std::span<const Aabb> boxes, bool high) {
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
inline BoxProbabilityFunction python_probability(nb::callable fn) {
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

// A tree built for a query's choice (query_build.h) as {"kept": name, "predicted": {name: cost}}.
inline nb::dict choice_dict(const QueryChoice& choice) {
    nb::dict predicted, out;
    for (std::size_t c = 0; c < kQueryCandidateNames.size(); ++c) predicted[kQueryCandidateNames[c]] = choice.predicted[c];
    out["kept"] = kQueryCandidateNames[std::size_t(choice.kept)];
    out["predicted"] = predicted;
    return out;
}

// Keeps what the builder reports of each node, for Python's DataFrame.
struct Construction final : BuildObserver {
    std::vector<NodeInfo> nodes;
    void on_node(const NodeInfo& n) override { nodes.push_back(n); }
};

// The module's parts, one a file; module.cpp calls them in this order.
void bind_areas(nb::module_& m);       // areas.cpp: InfluenceArea, PlaneArea, PointArea
void bind_visibility(nb::module_& m);  // visibility.cpp: Visibility
void bind_build(nb::module_& m);       // build.cpp: the enums, BuildParams, Construction
void bind_bvh(nb::module_& m);         // bvh.cpp: TriangleBvh
void bind_scene(nb::module_& m);       // scene.cpp: Scene
void bind_files(nb::module_& m);       // files.cpp: saved files, the Morton order, brute force

}  // namespace bvhlab::bindings
