// libFuzzer target: a mesh, build parameters and rays from bytes. Bad input must be refused
// with std::invalid_argument; what is built must answer every mode exactly as brute force.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <stdexcept>
#include <vector>

#include "bvhlab/reference.h"
#include "bvhlab/triangle_bvh.h"
#include "input.h"

using namespace bvhlab;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    fuzz::Input in(data, size);
    std::uint8_t config = 0, nv = 0, nf = 0, nr = 0;
    if (!in.read(config) || !in.read(nv) || !in.read(nf) || !in.read(nr)) return 0;
    const bool grid = config & 0x80;
    std::vector<Vec3> vertices(nv % 48);
    for (Vec3& v : vertices)
        if (!in.coordinate(v.x, grid) || !in.coordinate(v.y, grid) || !in.coordinate(v.z, grid)) return 0;
    std::vector<Face> faces(nf % 48);
    for (Face& f : faces)
        for (std::uint32_t& c : f) {
            std::uint8_t k;
            if (!in.read(k)) return 0;
            c = k == 255 ? 0xffffffffu : k % 56;  // some out of range
        }
    std::vector<Ray> rays(nr % 24);
    for (Ray& r : rays) {
        if (!in.coordinate(r.org.x, grid) || !in.coordinate(r.org.y, grid) || !in.coordinate(r.org.z, grid) ||
            !in.coordinate(r.dir.x, grid) || !in.coordinate(r.dir.y, grid) || !in.coordinate(r.dir.z, grid))
            return 0;
        std::uint8_t segment = 0;
        in.read(segment);
        r.tmin = segment & 1 ? -1.0f : 0.0f;
        r.tmax = segment & 2 ? float(segment >> 2) / 4.0f : kInf;
    }
    BuildParams params;
    params.width = (config & 3) == 0 ? 2 : (config & 3) == 1 ? 4 : 8;
    params.max_triangles_per_leaf = 1 + (config >> 2) % 2;
    params.max_leaf_size = params.max_triangles_per_leaf + (config >> 3) % 6;
    params.collapse.max_leaf_size = 1 + (config >> 4) % 8;
    params.parallel_threshold = 8;
    params.spatial_splits = (nr >> 5) & 1;  // the ray count's high bits: spatial splits, reinsertion
    params.optimize = nr >> 6;
    const Mesh mesh{vertices, faces};
    std::optional<TriangleBvh> bvh;
    try {
        bvh.emplace(mesh, params, 0);
    } catch (const std::invalid_argument&) {
        return 0;  // refused, with a message
    }
    std::vector<Hit> closest(rays.size()), any(rays.size()), all(rays.size());
    std::vector<std::uint32_t> counts(rays.size());
    std::vector<TraversalStats> stats(rays.size());
    try {
        bvh->intersect(rays, Mode::closest, closest, {}, {}, 0);
    } catch (const std::invalid_argument&) {
        return 0;  // a bad ray, refused
    }
    bvh->intersect(rays, Mode::any, any, {}, {}, 0);
    bvh->intersect(rays, Mode::all, all, stats, counts, 0);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        std::uint32_t want_count = 0;
        const Hit want = brute_force_intersect(mesh, rays[i], Mode::closest);
        (void)brute_force_intersect(mesh, rays[i], Mode::all, &want_count);
        const TraversalStats ref = brute_force_all_hits_stats(*bvh, rays[i]);
        if (closest[i].prim != want.prim || closest[i].t != want.t || closest[i].u != want.u ||
            closest[i].v != want.v || all[i].prim != want.prim || counts[i] != want_count ||
            any[i].found() != want.found() || stats[i].box_tests != ref.box_tests ||
            stats[i].triangle_tests != ref.triangle_tests)
            std::abort();  // a wrong answer
    }
    // The coherent order (sorted, traced, answers put back): each ray's answer as in the caller's order.
    std::vector<Hit> coherent_closest(rays.size()), coherent_any(rays.size());
    bvh->intersect(rays, Mode::closest, coherent_closest, {}, {}, 0, RayOrder::coherent);
    bvh->intersect(rays, Mode::any, coherent_any, {}, {}, 0, RayOrder::coherent);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const Hit& want = closest[i];
        const Hit& got = coherent_closest[i];
        if (got.prim != want.prim || got.t != want.t || got.u != want.u || got.v != want.v ||
            coherent_any[i].found() != any[i].found())
            std::abort();  // the coherent order's answer differs from the caller order's
    }
    return 0;
}
