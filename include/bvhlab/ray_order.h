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

// `items` in `order`: out[j] = items[order[j]] (in parallel; `out` holds order.size() items).
// An order of 64-bit items is one of radix_sort's (key << 32 | index): its low 32 bits are the
// index.
template <class T, class I>
void gather(std::span<const T> items, std::span<const I> order, T* out) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, order.size(), 4096), [&](const auto& r) {
        for (std::size_t j = r.begin(); j < r.end(); ++j) out[j] = items[std::uint32_t(order[j])];
    });
}

// (key << 32 | index) pairs, each key below 2^bits (bits <= 32), sorted by key in place, stable:
// a least significant digit radix sort, as few passes as digits of at most 11 bits allow.
void radix_sort(std::span<std::uint64_t> items, int bits);
// The permutation alone: order[j] is the index of the j-th smallest key.
[[nodiscard]] std::vector<std::uint32_t> radix_order(std::span<const std::uint32_t> keys, int bits);

// A Morton (Z-curve) order of the batch by origin and direction: each of the six coordinates is
// scaled to its range over the batch, and the 24 bits of the key are shared among those that
// vary (a plane area's rays by origin, a point area's by direction, others by both), at most 8 each.
[[nodiscard]] std::vector<std::uint32_t> morton_order(std::span<const Ray> rays);

}  // namespace bvhlab
