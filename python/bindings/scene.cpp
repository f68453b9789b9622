// The specialised scene: local trees for influence areas, the global one, the index.
#include "bindings.h"

namespace bvhlab::bindings {

namespace {

// The Python names of SceneParams::ray_space.
RaySpaceTrees parse_ray_space(const std::string& name) {
    if (name == "auto") return RaySpaceTrees::where_cheaper;
    if (name == "off") return RaySpaceTrees::off;
    if (name == "always") return RaySpaceTrees::always;
    throw ParameterError("unknown ray_space '" + name + "' (expected 'auto', 'off' or 'always')");
}

}  // namespace

void bind_scene(nb::module_& m) {
    nb::class_<Scene>(m, "Scene")
        .def(
            "__init__",
            [](Scene* self, const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces,
               const std::vector<const InfluenceArea*>& areas, const BuildParams& local, const BuildParams& global,
               const std::string& index, int max_depth, int resolution, double affinity_deg, bool compat_paper,
               bool paper_octree, const std::string& local_query, int visibility_resolution, int threads,
               const std::vector<Construction*>& records, const std::string& ray_space) {
                SceneParams p;
                p.ray_space = parse_ray_space(ray_space);
                p.local_query = as_mode(local_query);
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
            "affinity_deg"_a, "compat_paper"_a, "paper_octree"_a, "local_query"_a, "visibility_resolution"_a,
            "threads"_a, "records"_a, "ray_space"_a)
        .def("save", [](const Scene& s) { return as_bytes(s.save()); })
        .def_static(
            "load",
            [](const In<std::uint8_t, -1>& data, const std::vector<const InfluenceArea*>& areas,
               const std::string& source, const std::string& ray_space) {
                const std::string_view file(reinterpret_cast<const char*>(data.data()), data.shape(0));
                const RaySpaceTrees kept = parse_ray_space(ray_space);
                nb::gil_scoped_release release;
                return Scene::load(file, areas, source, kept);
            },
            "data"_a, "areas"_a, "source"_a, "ray_space"_a)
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
            "local_query_build",
            [](const Scene& s, std::size_t i) -> std::optional<nb::dict> {
                const QueryChoice* choice = s.local_query_build(i);
                if (!choice) return std::nullopt;
                return choice_dict(*choice);
            },
            "area"_a)
        .def("ray_space_bytes",  // per area: its ray-space tree's bytes, 0 where it has none
             [](const Scene& s) {
                 std::vector<std::size_t> bytes(s.area_count());
                 for (std::size_t i = 0; i < bytes.size(); ++i)
                     bytes[i] = s.space_tree(i) ? s.space_tree(i)->memory_bytes() : 0;
                 return bytes;
             })
        .def("ray_space_layouts",  // per area: "tree" or "grid", "" where it has none
             [](const Scene& s) {
                 std::vector<std::string> layouts(s.area_count());
                 for (std::size_t i = 0; i < layouts.size(); ++i)
                     if (s.space_tree(i)) layouts[i] = kSpaceLayoutNames[std::size_t(s.space_tree(i)->layout())];
                 return layouts;
             })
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
}

}  // namespace bvhlab::bindings
