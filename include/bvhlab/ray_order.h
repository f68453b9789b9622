// Coherent orders of ray batches: rays that travel together traced one after another (and in
// packets), so that they meet the same nodes while those are in cache. The order is a
// permutation; answers go back to the caller's order.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "bvhlab/geometry.h"

namespace bvhlab {

// How a batch is traced: in the caller's order, ray by ray, or in a coherent order, in packets
// where the tree is wide (the same answers, ray by ray; counters always come from the caller's
// order, ray by ray, since they are the cost model's).
enum class RayOrder { caller, coherent };

// The permutation that sorts `keys` (each below 2^bits, bits <= 32), stable: a least
// significant digit radix sort, eight bits a pass.
[[nodiscard]] std::vector<std::uint32_t> radix_order(std::span<const std::uint32_t> keys, int bits);

// A Morton (Z-curve) order of the batch by origin and direction: each of the six coordinates is
// scaled to its range over the batch, and the 24 bits of the key are shared among those that
// vary (a plane area's rays by origin, a point area's by direction, others by both), at most 8 each.
[[nodiscard]] std::vector<std::uint32_t> morton_order(std::span<const Ray> rays);

}  // namespace bvhlab
