// What the builder's split finders share (object_split.h, spatial_split.h): the references they
// move, a candidate split, the sweep that weighs every plane between a row of bins under the
// build's probability, and the parallel reduction that fills bins.
#pragma once

#include <tbb/blocked_range.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "simd.h"

namespace bvhlab::detail {

inline constexpr std::size_t kBinningGrain = 8192;
inline constexpr int kMaxBins = 256;

// A primitive as the builder moves it: its box, with its index in the spare lane of `lo`
// (never used in arithmetic). Partitioning moves these 32 bytes, so binning reads memory in
// order. The split key is lo + hi, twice the box centre.
struct PrimRef {
    Box4 box;
    [[nodiscard]] std::uint32_t id() const { return lane_bits(box.lo, 3); }
    [[nodiscard]] V4 key() const { return xyz(box.lo) + box.hi; }
};

// A candidate split: plane `bin` on `axis`, with cost C_tri (P_L n_L + P_R n_R).
struct Candidate {
    int axis = -1, bin = -1;
    double cost = kInf, p_left = 0, p_right = 0;
    [[nodiscard]] bool valid() const { return axis >= 0; }
};

[[nodiscard]] inline Aabb aabb(const Box4& b) { return {{b.lo[0], b.lo[1], b.lo[2]}, {b.hi[0], b.hi[1], b.hi[2]}}; }

// Bins per axis for a node of n primitives: fewer for small nodes, whose sweeps would
// otherwise cost more than their binning.
[[nodiscard]] inline int bins_for(std::uint32_t n, int bins) { return std::clamp(int(n) / 4, std::min(bins, 4), bins); }

// A box for scratch arrays: no initialisation (a sweep fills only the entries it uses).
struct BoxCorners {
    V4 lo, hi;
};

// P of many boxes: in one call where the probability takes batches, else one by one.
template <class P>
void probabilities(const P& probability, std::span<const BoxCorners> boxes, std::span<double> out) {
    if constexpr (requires { probability.batch(std::span<const Aabb>{}, out); }) {
        std::vector<Aabb> plain(boxes.size());
        for (std::size_t i = 0; i < boxes.size(); ++i) plain[i] = aabb(Box4(boxes[i].lo, boxes[i].hi));
        probability.batch(plain, out);
    } else {
        for (std::size_t i = 0; i < boxes.size(); ++i) out[i] = probability(Box4(boxes[i].lo, boxes[i].hi));
    }
}

// The cheapest of the planes between nb bins on `axis` under P, at c_tri a primitive: plane b
// (between bins b and b + 1) has the bins 0..b on its left, with the references that start
// there (enter), and the bins b + 1.. on its right, with those that end there (exit); for
// object bins both are the bin's count. Planes after a bin with nothing in it repeat the one
// before (passed over, and P, dear under PAH, is not evaluated), and planes with no reference
// on a side split nothing.
template <class BoxOf, class Enter, class Exit, class P>
[[nodiscard]] Candidate cheapest_plane(int axis, int nb, const BoxOf& box_of, const Enter& enter, const Exit& exit,
                                       const P& probability, double c_tri) {
    std::array<BoxCorners, kMaxBins> right;
    std::array<std::uint32_t, kMaxBins> right_n;
    Box4 acc;
    std::uint32_t count = 0;
    for (int b = nb - 1; b > 0; --b) {
        count += exit(b);
        acc.extend(box_of(b));
        right[b] = {acc.lo, acc.hi};
        right_n[b] = count;
    }
    std::array<BoxCorners, 2 * kMaxBins> children;  // left, right of each plane weighed
    std::array<int, kMaxBins> planes;
    std::array<std::uint32_t, kMaxBins> left_n;
    int weighed = 0;
    acc = Box4{};
    count = 0;
    for (int b = 0; b < nb - 1; ++b) {
        const Box4& box = box_of(b);
        if (!(box.lo[axis] <= box.hi[axis])) continue;
        acc.extend(box);
        count += enter(b);
        if (right_n[b + 1] == 0) break;
        if (count == 0) continue;
        planes[weighed] = b;
        left_n[weighed] = count;
        children[2 * weighed] = {acc.lo, acc.hi};
        children[2 * weighed + 1] = right[b + 1];
        ++weighed;
    }
    std::array<double, 2 * kMaxBins> p;
    probabilities(probability, std::span<const BoxCorners>(children.data(), 2 * weighed),
                  std::span<double>(p.data(), 2 * weighed));
    Candidate best;
    for (int i = 0; i < weighed; ++i) {
        const int b = planes[i];
        const double cost = c_tri * (p[2 * i] * left_n[i] + p[2 * i + 1] * right_n[b + 1]);
        if (cost < best.cost) best = {axis, b, cost, p[2 * i], p[2 * i + 1]};
    }
    return best;
}

// The bins of the references [begin, end) by a parallel reduction from `empty` bins, which
// `fill(bins, b, e)` adds the references [b, e) to and `merge` joins: exact merges (min, max,
// integer sums), so the same bins for any split of the work. Each worker's bins are made once
// and filled chunk after chunk (bins of a few tens of kilobytes: copied a chunk, the copies
// cost a tenth of the build).
template <class Bins, class Fill>
[[nodiscard]] std::unique_ptr<Bins> reduce_bins(std::uint32_t begin, std::uint32_t end, const Bins& empty,
                                                const Fill& fill) {
    struct Body {
        const Bins& empty;
        const Fill& fill;
        std::unique_ptr<Bins> bins;
        Body(const Bins& e, const Fill& f) : empty(e), fill(f), bins(std::make_unique<Bins>(e)) {}
        Body(Body& other, tbb::split) : Body(other.empty, other.fill) {}
        void operator()(const tbb::blocked_range<std::uint32_t>& r) { fill(*bins, r.begin(), r.end()); }
        void join(Body& other) { bins->merge(*other.bins); }
    };
    Body body(empty, fill);
    tbb::parallel_reduce(tbb::blocked_range<std::uint32_t>(begin, end, kBinningGrain), body);
    return std::move(body.bins);
}

}  // namespace bvhlab::detail
