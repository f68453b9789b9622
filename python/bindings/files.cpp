// The Python package's saved files, the Morton order of a batch, and brute-force answers.
#include "bindings.h"

namespace bvhlab::bindings {

void bind_files(nb::module_& m) {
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

}  // namespace bvhlab::bindings
