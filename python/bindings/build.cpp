// The build parameters by name, and the per-node records of a build.
#include "bindings.h"

namespace bvhlab::bindings {

void bind_build(nb::module_& m) {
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

    m.def("release_build_memory", &release_build_memory,
          "Frees the temporary memory that builds keep for the next build (build.h).");
}

}  // namespace bvhlab::bindings
