#include "bvhlab/ray_order.h"

#include <tbb/parallel_reduce.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <utility>

#include "scratch.h"

namespace bvhlab {

void radix_sort(std::span<std::uint64_t> items, int bits) {
    const std::size_t n = items.size();
    // As few passes as digits of at most 11 bits allow (a chunk's counts, 2^11 of them, stay in
    // the first-level cache), the bits shared evenly among them.
    const int passes = (bits + 10) / 11;
    if (passes == 0 || n == 0) return;
    const int digit_bits = (bits + passes - 1) / passes;
    const std::size_t digits = std::size_t(1) << digit_bits;
    // Each pass reads the pairs side by side from one buffer and writes them to the other. It
    // counts the digits of every chunk, then each chunk writes its items from its own offsets:
    // chunks in order and items in order within a chunk, so the sort is stable for any number
    // of chunks.
    const auto most = std::size_t(4 * tbb::this_task_arena::max_concurrency());
    const std::size_t chunks = std::clamp<std::size_t>(n / 32768, 1, most);
    const std::size_t size = (n + chunks - 1) / chunks;
    const auto chunk_range = [&](std::size_t c) {
        return tbb::blocked_range<std::size_t>(c * size, std::min(n, (c + 1) * size));
    };
    detail::ScratchArray<std::uint64_t> other(n);
    std::uint64_t* from = items.data();
    std::uint64_t* to = other.data();
    std::vector<std::uint32_t> offset(chunks * digits);
    const std::uint64_t mask = digits - 1;
    for (int p = 0; p < passes; ++p) {
        const int shift = 32 + digit_bits * p;
        tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
            std::uint32_t* count = &offset[c * digits];
            std::fill(count, count + digits, 0u);
            const auto r = chunk_range(c);
            for (std::size_t i = r.begin(); i < r.end(); ++i) ++count[from[i] >> shift & mask];
        });
        std::uint32_t sum = 0;
        for (std::size_t digit = 0; digit < digits; ++digit)
            for (std::size_t c = 0; c < chunks; ++c) sum += std::exchange(offset[c * digits + digit], sum);
        tbb::parallel_for(std::size_t(0), chunks, [&](std::size_t c) {
            std::uint32_t* at = &offset[c * digits];
            const auto r = chunk_range(c);
            for (std::size_t i = r.begin(); i < r.end(); ++i) to[at[from[i] >> shift & mask]++] = from[i];
        });
        std::swap(from, to);
    }
    if (from != items.data()) std::copy(from, from + n, items.data());  // an odd number of passes
}

std::vector<std::uint32_t> radix_order(std::span<const std::uint32_t> keys, int bits) {
    detail::ScratchArray<std::uint64_t> items(keys.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, keys.size(), 4096), [&](const auto& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) items[i] = std::uint64_t(keys[i]) << 32 | i;
    });
    radix_sort(std::span<std::uint64_t>(items.data(), items.size()), bits);
    std::vector<std::uint32_t> order(items.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, items.size(), 4096), [&](const auto& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) order[i] = std::uint32_t(items[i]);
    });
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
    const BitSpread spread(per, count);
    double scale[6];
    for (int d = 0; d < count; ++d) scale[d] = cells / (double(range.hi[dims[d]]) - range.lo[dims[d]]);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 4096), [&](const auto& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) {
            const Ray& ray = rays[i];
            const float x[6] = {ray.org.x, ray.org.y, ray.org.z, ray.dir.x, ray.dir.y, ray.dir.z};
            std::uint32_t key = 0;
            for (int d = 0; d < count; ++d) {
                const double f = (double(x[dims[d]]) - range.lo[dims[d]]) * scale[d];
                key |= spread(std::uint32_t(std::clamp(f, 0.0, double(cells - 1)))) << d;
            }
            keys[i] = key;
        }
    });
    return radix_order(keys, per * count);
}

}  // namespace bvhlab
