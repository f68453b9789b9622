#include "bvhlab/ray_order.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <utility>

namespace bvhlab {

std::vector<std::uint32_t> radix_order(std::span<const std::uint32_t> keys, int bits) {
    const std::size_t n = keys.size();
    const int passes = (bits + 7) / 8;
    // (key, index) pairs, so that each pass reads and writes side by side; every pass's counts
    // in one read of the keys.
    std::vector<std::uint64_t> items(n), next(passes > 0 ? n : 0);
    std::vector<std::array<std::uint32_t, 256>> start(std::size_t(passes), std::array<std::uint32_t, 256>{});
    for (std::size_t i = 0; i < n; ++i) {
        items[i] = std::uint64_t(keys[i]) << 32 | i;
        for (int p = 0; p < passes; ++p) ++start[std::size_t(p)][keys[i] >> (8 * p) & 255];
    }
    for (int p = 0; p < passes; ++p) {
        std::array<std::uint32_t, 256>& offset = start[std::size_t(p)];
        std::uint32_t sum = 0;
        for (std::uint32_t& c : offset) sum += std::exchange(c, sum);
        const int shift = 32 + 8 * p;
        for (const std::uint64_t item : items) next[offset[item >> shift & 255]++] = item;
        std::swap(items, next);
    }
    std::vector<std::uint32_t> order(n);
    for (std::size_t i = 0; i < n; ++i) order[i] = std::uint32_t(items[i]);
    return order;
}

namespace {

// The range of each of the six coordinates (origin, direction) over the batch.
struct Ranges {
    std::array<float, 6> lo, hi;
    Ranges() {
        lo.fill(kInf);
        hi.fill(-kInf);
    }
    void add(const Ray& r) {
        const float x[6] = {r.org.x, r.org.y, r.org.z, r.dir.x, r.dir.y, r.dir.z};
        for (int k = 0; k < 6; ++k) {
            lo[k] = std::min(lo[k], x[k]);
            hi[k] = std::max(hi[k], x[k]);
        }
    }
    void add(const Ranges& o) {
        for (int k = 0; k < 6; ++k) {
            lo[k] = std::min(lo[k], o.lo[k]);
            hi[k] = std::max(hi[k], o.hi[k]);
        }
    }
};

}  // namespace

std::vector<std::uint32_t> morton_order(std::span<const Ray> rays) {
    const Ranges range = tbb::parallel_reduce(
        tbb::blocked_range<std::size_t>(0, rays.size(), 4096), Ranges{},
        [&](const auto& r, Ranges acc) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) acc.add(rays[i]);
            return acc;
        },
        [](Ranges a, const Ranges& b) {
            a.add(b);
            return a;
        });
    // The coordinates that vary share 24 bits (at most 8 each): three passes of the sort.
    int dims[6], count = 0;
    for (int k = 0; k < 6; ++k)
        if (range.hi[k] > range.lo[k]) dims[count++] = k;
    std::vector<std::uint32_t> keys(rays.size(), 0);
    if (count == 0) return radix_order(keys, 0);
    const int per = std::min(8, 24 / count);
    const std::uint32_t cells = 1u << per;
    // spread[d][q]: the bits of q, `count` apart from bit d on (a lookup instead of a loop).
    std::vector<std::uint32_t> spread(std::size_t(count) * cells, 0);
    double scale[6];
    for (int d = 0; d < count; ++d) {
        scale[d] = cells / (double(range.hi[dims[d]]) - range.lo[dims[d]]);
        for (std::uint32_t q = 0; q < cells; ++q)
            for (int b = 0; b < per; ++b) spread[std::size_t(d) * cells + q] |= (q >> b & 1u) << (b * count + d);
    }
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 4096), [&](const auto& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) {
            const Ray& ray = rays[i];
            const float x[6] = {ray.org.x, ray.org.y, ray.org.z, ray.dir.x, ray.dir.y, ray.dir.z};
            std::uint32_t key = 0;
            for (int d = 0; d < count; ++d) {
                const double f = (double(x[dims[d]]) - range.lo[dims[d]]) * scale[d];
                key |= spread[std::size_t(d) * cells + std::uint32_t(std::clamp(f, 0.0, double(cells - 1)))];
            }
            keys[i] = key;
        }
    });
    return radix_order(keys, per * count);
}

}  // namespace bvhlab
