// Influence areas: the exact P of boxes, rays sampled from them, their volumes and windows.
#include "bindings.h"

namespace bvhlab::bindings {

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

    m.def(
        "first_covering",
        [](const std::vector<const InfluenceArea*>& areas, const In<float, -1, 8>& rays, double cos_tolerance,
           double tolerance, Out<std::int32_t, -1> out) {
            const auto r = as_rays(rays);
            nb::gil_scoped_release release;
            first_covering(areas, r, cos_tolerance, tolerance, std::span<std::int32_t>(out.data(), out.shape(0)));
        },
        "areas"_a, "rays"_a, "cos_tolerance"_a, "tolerance"_a, "out"_a);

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

}  // namespace bvhlab::bindings
