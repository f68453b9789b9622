// Coherent orders of ray batches: rays that travel together traced one after another (and in
// packets), so that they meet the same nodes while those are in cache. The order is a
// permutation; answers go back to the caller's order.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "bvhlab/geometry.h"

namespace bvhlab {

// How a batch is traced: in the caller's order, ray by ray, or in a coherent order, in packets
// where the tree is wide (the same answers, ray by ray; counters always come from the caller's
// order, ray by ray, since they are the cost model's).
enum class RayOrder { caller, coherent };
inline constexpr std::array<const char*, 2> kRayOrderNames = {"caller", "coherent"};

// The bits of a `bits`-bit value spread `stride` apart (bit b to bit b * stride), by table: the
// step of interleaving coordinates into a Morton key.
class BitSpread {
public:
    BitSpread(int bits, int stride) : table_(std::size_t(1) << bits, 0) {
        for (std::uint32_t q = 0; q < table_.size(); ++q)
            for (int b = 0; b < bits; ++b) table_[q] |= (q >> b & 1u) << (b * stride);
    }
    [[nodiscard]] std::uint32_t operator()(std::uint32_t q) const { return table_[q]; }

private:
    std::vector<std::uint32_t> table_;
};

// `items` in `order`: out[j] = items[order[j]] (in parallel).
template <class T>
[[nodiscard]] std::vector<T> gather(std::span<const T> items, std::span<const std::uint32_t> order) {
    std::vector<T> out(order.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), 4096), [&](const auto& r) {
        for (std::size_t j = r.begin(); j < r.end(); ++j) out[j] = items[order[j]];
    });
    return out;
}

// The inverse: out[order[j]] = items[j] (in parallel).
template <class T>
void scatter(std::span<const T> items, std::span<const std::uint32_t> order, std::span<T> out) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), 4096), [&](const auto& r) {
        for (std::size_t j = r.begin(); j < r.end(); ++j) out[order[j]] = items[j];
    });
}

// The permutation that sorts `keys` (each below 2^bits, bits <= 32), stable: a least
// significant digit radix sort, eight bits a pass.
[[nodiscard]] std::vector<std::uint32_t> radix_order(std::span<const std::uint32_t> keys, int bits);

// A Morton (Z-curve) order of the batch by origin and direction: each of the six coordinates is
// scaled to its range over the batch, and the 24 bits of the key are shared among those that
// vary (a plane area's rays by origin, a point area's by direction, others by both), at most 8 each.
[[nodiscard]] std::vector<std::uint32_t> morton_order(std::span<const Ray> rays);

}  // namespace bvhlab
