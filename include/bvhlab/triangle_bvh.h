// A BVH over a triangle mesh: the tree plus the triangles in leaf order, and the queries.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "bvhlab/build.h"
#include "bvhlab/bvh.h"
#include "bvhlab/mesh.h"
#include "bvhlab/stats.h"
#include "bvhlab/traverse.h"

namespace bvhlab {

// Wall-clock seconds of the phases of a TriangleBvh's construction.
struct BuildTimings {
    double prepare = 0;  // validation, triangle boxes, degenerate triangles set aside
    double tree = 0;     // the builder: binning, splitting, partitioning, layout
    double reorder = 0;  // triangles copied into leaf order
};

class TriangleBvh {
public:
    // Validates the mesh (see Mesh::validate) and builds over its non-degenerate triangles, or
    // over those of `subset` (face indices) when it is not empty. PAH and SPFH need `area`.
    explicit TriangleBvh(const Mesh& mesh, const BuildParams& params = {}, int threads = 0,
                         const InfluenceArea* area = nullptr, BuildObserver* observer = nullptr,
                         std::span<const std::uint32_t> subset = {});

    [[nodiscard]] const Bvh& bvh() const { return bvh_; }
    [[nodiscard]] const BuildTimings& timings() const { return timings_; }
    [[nodiscard]] std::size_t triangle_count() const { return tris_.size(); }
    [[nodiscard]] std::size_t memory_bytes() const { return bvh_.memory_bytes() + tris_.size() * sizeof(Triangle); }

    // One ray. Ties in t go to the smaller triangle index, so the answer does not depend on the
    // tree. In `all` mode the hit is the nearest one and *hit_count counts every hit.
    template <Mode mode, class Stats = NoStats>
    [[nodiscard]] Hit intersect(const Ray& ray, Stats& stats, std::uint32_t* hit_count = nullptr) const {
        Hit hit;
        // Set up for triangles at the first leaf: most rays of a wide camera never reach one.
        std::optional<TriangleRay> shear;
        std::uint32_t hits = 0;
        traverse<mode>(bvh_, ray, stats, [&](const Node& leaf, float& tmax) {
            if (!shear) shear.emplace(ray);
            const TriangleRay& tri_ray = *shear;
            for (std::uint32_t i = leaf.first, end = leaf.first + leaf.count; i < end; ++i) {
                stats.triangle();
                float t, u, v;
                if (!tri_ray.intersect(tris_[i], ray.tmin, tmax, t, u, v)) continue;
                const auto prim = std::int32_t(bvh_.prim_ids[i]);
                if constexpr (mode == Mode::any) {
                    hit = {t, prim, u, v};
                    return true;
                }
                ++hits;
                if (t < hit.t || (t == hit.t && prim < hit.prim)) {
                    hit = {t, prim, u, v};
                    if constexpr (mode == Mode::closest) tmax = t;
                }
            }
            return false;
        });
        if (hit_count) *hit_count = mode == Mode::any ? std::uint32_t(hit.found()) : hits;
        return hit;
    }

    // A batch, in parallel (threads <= 0: all cores). Rays are validated first. `stats` and
    // `hit_counts` are filled when not empty; each must then be as long as `rays`.
    void intersect(std::span<const Ray> rays, Mode mode, std::span<Hit> hits, std::span<TraversalStats> stats = {},
                   std::span<std::uint32_t> hit_counts = {}, int threads = 0) const;

private:
    Bvh bvh_;
    std::vector<Triangle> tris_;  // tris_[i] is face bvh_.prim_ids[i]
    BuildTimings timings_;
};

}  // namespace bvhlab
