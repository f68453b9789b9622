// An area's visibility over its window (visibility.h): its rays, depths and weights as numpy
// arrays the caller allocates, and P_reach of many boxes.
#include "bindings.h"

namespace bvhlab::bindings {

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
            "lo"_a, "hi"_a, "out"_a)
        .def(
            "traced_cost",
            [](const Visibility& v, const TriangleBvh& bvh, const std::string& mode, float c_box, float c_tri,
               int threads) {
                const Mode m = as_mode(mode);
                nb::gil_scoped_release release;
                return v.traced_cost(bvh, m, {c_box, c_tri}, threads);
            },
            "bvh"_a, "mode"_a, "c_box"_a, "c_tri"_a, "threads"_a);
}

}  // namespace bvhlab::bindings
