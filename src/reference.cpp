#include "bvhlab/reference.h"

namespace bvhlab {

Hit brute_force_intersect(const Mesh& mesh, const Ray& ray, Mode mode, std::uint32_t* hit_count) {
    const TriangleRay tri_ray(ray);
    Hit hit;
    std::uint32_t hits = 0;
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
        const Triangle tri = mesh.triangle(f);
        if (tri.degenerate()) continue;
        float t, u, v;
        const float tmax = mode == Mode::closest ? std::min(ray.tmax, hit.t) : ray.tmax;
        if (!tri_ray.intersect(tri, ray.tmin, tmax, t, u, v)) continue;
        ++hits;
        if (t < hit.t) hit = {t, std::int32_t(f), u, v};  // input order: ties keep the smaller index
        if (mode == Mode::any) break;
    }
    if (hit_count) *hit_count = hits;
    return hit;
}

TraversalStats brute_force_all_hits_stats(const Bvh& bvh, const Ray& ray) {
    TraversalStats stats;
    if (bvh.empty()) return stats;
    const BoxRay box_ray(ray);
    stats.box(1);
    bvh.for_each_node([&](std::uint32_t i, int) {
        const Node& n = bvh.nodes[i];
        if (box_ray.enter(n.box(), ray.tmin, ray.tmax) == kInf) return;
        if (n.is_leaf()) {
            stats.leaf();
            stats.triangle_tests += n.count;
        } else {
            stats.interior();
            stats.box(2);
        }
    });
    return stats;
}

template <int N>
TraversalStats brute_force_all_hits_stats(const WideBvh<N>& bvh, const Ray& ray) {
    TraversalStats stats;
    if (bvh.empty()) return stats;
    const BoxRay box_ray(ray);
    auto meets = [&](const Aabb& b) {
        const float box[8] = {b.lo.x, b.lo.y, b.lo.z, 0, b.hi.x, b.hi.y, b.hi.z, 0};
        return box_ray.enter(box, ray.tmin, ray.tmax) != kInf;
    };
    stats.box(1);
    bvh.for_each_node([&](std::uint32_t i, const Aabb& box, int) {
        if (!meets(box)) return;
        const WideNode<N>& n = bvh.nodes[i];
        stats.interior();
        stats.box(std::uint32_t(n.children()));
        for (int c = 0; c < n.children(); ++c) {
            if (n.count[c] == 0 || !meets(n.child_bounds(c))) continue;
            stats.leaf();
            stats.triangle_tests += n.count[c];
        }
    });
    return stats;
}

template TraversalStats brute_force_all_hits_stats(const WideBvh<4>&, const Ray&);
template TraversalStats brute_force_all_hits_stats(const WideBvh<8>&, const Ray&);

TraversalStats brute_force_all_hits_stats(const TriangleBvh& bvh, const Ray& ray) {
    switch (bvh.width()) {
        case 4: return brute_force_all_hits_stats(bvh.wide4(), ray);
        case 8: return brute_force_all_hits_stats(bvh.wide8(), ray);
        default: return brute_force_all_hits_stats(bvh.bvh(), ray);
    }
}

}  // namespace bvhlab
