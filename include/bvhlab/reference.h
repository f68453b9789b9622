// Brute-force answers that the tests hold the BVH queries to.
#pragma once

#include <cstdint>

#include "bvhlab/bvh.h"
#include "bvhlab/mesh.h"
#include "bvhlab/stats.h"
#include "bvhlab/traverse.h"
#include "bvhlab/triangle_bvh.h"
#include "bvhlab/wide_bvh.h"

namespace bvhlab {

// Tests every non-degenerate triangle in input order, with the tie rule of TriangleBvh.
[[nodiscard]] Hit brute_force_intersect(const Mesh& mesh, const Ray& ray, Mode mode,
                                        std::uint32_t* hit_count = nullptr);

// The counters an all-hits traversal must produce, found without walking the tree: every
// node's box is tested on its own (a child's box lies inside its parent's).
[[nodiscard]] TraversalStats brute_force_all_hits_stats(const Bvh& bvh, const Ray& ray);
template <int N>
[[nodiscard]] TraversalStats brute_force_all_hits_stats(const WideBvh<N>& bvh, const Ray& ray);
// Of the tree the queries trace.
[[nodiscard]] TraversalStats brute_force_all_hits_stats(const TriangleBvh& bvh, const Ray& ray);

}  // namespace bvhlab
