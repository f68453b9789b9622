// A triangle BVH: built, traced in batches, costed, saved and loaded.
#include "bindings.h"

namespace bvhlab::bindings {

void bind_bvh(nb::module_& m) {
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
                if (visibility) custom = visibility->reach_function();
                nb::gil_scoped_release release;
                new (self) TriangleBvh(mesh, params, threads, area, record, faces_subset, custom ? &custom : nullptr);
            },
            "vertices"_a, "faces"_a, "params"_a, "threads"_a, "area"_a.none(), "record"_a.none(), "subset"_a.none(),
            "probability"_a.none() = nb::none(), "visibility"_a.none() = nb::none())
        .def_static(
            "build_for_query",
            [](const In<float, -1, 3>& vertices, const In<std::uint32_t, -1, 3>& faces, const BuildParams& params,
               const std::string& query, const InfluenceArea& area, const Visibility& visibility, int threads,
               Construction* record, std::optional<In<std::uint32_t, -1>> subset) {
                // (tree, the candidate kept, each candidate's predicted cost by name)
                const Mesh mesh = as_mesh(vertices, faces);
                const Mode mode = as_mode(query);
                std::optional<std::span<const std::uint32_t>> faces_subset;
                if (subset) faces_subset = std::span<const std::uint32_t>{subset->data(), subset->shape(0)};
                QueryTree built;
                {
                    nb::gil_scoped_release release;
                    built = build_for_query(mesh, params, mode, area, visibility, threads, record, faces_subset);
                }
                return nb::make_tuple(std::move(*built.tree), choice_dict(built.choice));
            },
            "vertices"_a, "faces"_a, "params"_a, "query"_a, "area"_a, "visibility"_a, "threads"_a, "record"_a.none(),
            "subset"_a.none())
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

}

}  // namespace bvhlab::bindings
