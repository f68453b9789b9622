// The object split finder: references binned by their box centres on all three axes, the
// cheapest plane of an axis swept from the bins, and the partition that moves each reference to
// its side whole. The object median, for nodes whose centres cannot be binned apart.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "bvhlab/lanes.h"
#include "split.h"

namespace bvhlab::detail {

// Bins of all three axes: the box of axis k's bin b at boxes[k * n + b], the references of bin
// b on each axis in the lanes of counts[b]. Merging is exact (min, max, integer sums), so a
// parallel reduction gives the same bins as a sequential pass whatever the split of the work.
struct Binning {
    int n = 0;
    std::array<Box4, 3 * kMaxBins> boxes;
    std::array<I4, kMaxBins> counts;
    void reset(int count) {
        n = count;
        for (int i = 0; i < 3 * n; ++i) boxes[i] = Box4{};
        for (int i = 0; i < n; ++i) counts[i] = I4{};
    }
    void merge(const Binning& other) {
        for (int i = 0; i < 3 * n; ++i) boxes[i].extend(other.boxes[i]);
        for (int i = 0; i < n; ++i) counts[i] += other.counts[i];
    }
    [[nodiscard]] const Box4& box(int axis, int bin) const { return boxes[std::size_t(axis) * n + bin]; }
    [[nodiscard]] std::uint32_t count(int axis, int bin) const { return std::uint32_t(counts[bin][axis]); }
    // The two sides of plane `bin` on `axis`: the boxes of the bins either side extended into
    // `left` and `right`; returns the references on the left.
    std::uint32_t sides(int axis, int bin, Box4& left, Box4& right) const {
        std::uint32_t on_left = 0;
        for (int b = 0; b < n; ++b) {
            (b <= bin ? left : right).extend(box(axis, b));
            if (b <= bin) on_left += count(axis, b);
        }
        return on_left;
    }
};

// Maps a centre to its bin on each axis, relative to the node's centroid bounds.
struct BinMap {
    V4 origin, scale;
    int last;
    BinMap(const Box4& centroids, int bins) : origin(centroids.lo), last(bins - 1) {
        const V4 e = centroids.hi - centroids.lo;
        for (int k = 0; k < 3; ++k) scale[k] = e[k] > 0.0f ? float(bins) * (1.0f - 1e-6f) / e[k] : 0.0f;
        scale[3] = 0.0f;
    }
    // All three axes at once; the key's spare lane is masked off before any arithmetic.
    [[nodiscard]] I4 operator()(const V4& c) const {
        const I4 b = __builtin_convertvector((xyz(c) - origin) * scale, I4);
        return b < 0 ? I4{} : (b > last ? I4{} + last : b);
    }
    [[nodiscard]] int operator()(float c, int axis) const {
        return std::clamp(int((c - origin[axis]) * scale[axis]), 0, last);
    }
    // The largest coordinate on `axis` whose bin is at most `bin` (< last): the bin is a
    // monotone function of the coordinate (each rounding step is), so a centre is left of plane
    // `bin` exactly when its coordinate is at most this one.
    [[nodiscard]] float last_in(int bin, int axis) const {
        float t = origin[axis] + float(bin + 1) / scale[axis];
        while ((*this)(t, axis) > bin) t = std::nextafter(t, -kInf);
        for (float up = std::nextafter(t, kInf); (*this)(up, axis) <= bin; up = std::nextafter(t, kInf)) t = up;
        return t;
    }
};

// The half areas of three boxes, one a lane (lane 3: 0): Box4::half_area's operations, lane by lane.
[[nodiscard]] inline V4 half_areas(const Box4 (&boxes)[3]) {
    const V4 e0 = boxes[0].hi - boxes[0].lo, e1 = boxes[1].hi - boxes[1].lo, e2 = boxes[2].hi - boxes[2].lo;
    const V4 x{e0[0], e1[0], e2[0], 0.0f}, y{e0[1], e1[1], e2[1], 0.0f}, z{e0[2], e1[2], e2[2], 0.0f};
    const V4 area = x * y + y * z + z * x;
    return x >= 0.0f ? area : V4{};
}

// Each call reads a node's references [begin, end) from the array it is given.
class ObjectSplits {
public:
    // Nodes of at least `parallel_threshold` references are binned in parallel.
    explicit ObjectSplits(std::size_t parallel_threshold) : parallel_threshold_(parallel_threshold) {}

    // Bins of all three axes. Small nodes are the many: they use one thread's scratch. (A
    // thread waiting in parallel_reduce may run another node's task, so a large node's bins
    // are its own, in `large`.)
    const Binning& bin(const PrimRef* refs, std::uint32_t begin, std::uint32_t end, const BinMap& map,
                       Binning& scratch, std::unique_ptr<Binning>& large) const {
        const int nb = map.last + 1;
        if (end - begin < parallel_threshold_) {
            scratch.reset(nb);
            bin_range(refs, scratch, map, begin, end);
            return scratch;
        }
        auto empty = std::make_unique<Binning>();
        empty->reset(nb);
        large = reduce_bins(begin, end, *empty,
                            [&](Binning& acc, std::uint32_t b, std::uint32_t e) { bin_range(refs, acc, map, b, e); });
        return *large;
    }

    // The cheapest plane on one axis under P. An empty bin adds a plane that splits exactly
    // as its neighbour does, so it is passed over.
    template <class P>
    [[nodiscard]] static Candidate sweep(const Binning& binning, int axis, const P& probability, double c_tri) {
        const auto count = [&](int b) { return binning.count(axis, b); };
        return cheapest_plane(
            axis, binning.n, [&](int b) -> const Box4& { return binning.box(axis, b); }, count, count, probability,
            c_tri);
    }

    // The cheapest plane of the axes in `axes` (bit k: axis k) under SAH, P = half area x
    // inv_root: all three axes swept at once, their areas and costs in vector lanes. The same
    // candidate as sweep() with SahProbability taken axis by axis, the cheaper axis winning and
    // the lower one on ties (the same operations in the same order, lane by lane).
    [[nodiscard]] static Candidate sweep_sah(const Binning& binning, unsigned axes, double inv_root, double c_tri) {
        using D4 = double __attribute__((vector_size(32)));
        const int nb = binning.n;
        const Box4* row[3] = {&binning.boxes[0], &binning.boxes[std::size_t(nb)], &binning.boxes[2 * std::size_t(nb)]};
        std::array<V4, kMaxBins> right_area;
        std::array<I4, kMaxBins> right_n;
        Box4 acc[3];
        I4 count{};
        for (int b = nb - 1; b > 0; --b) {
            for (int k = 0; k < 3; ++k) acc[k].extend(row[k][b]);
            count += binning.counts[b];
            right_area[b] = half_areas(acc);
            right_n[b] = count;
        }
        const D4 inv = D4{} + inv_root, cost_tri = D4{} + c_tri;
        D4 best = D4{} + kInf, best_left = D4{}, best_right = D4{};
        I4 best_bin = I4{} - 1;
        const I4 allowed = I4{int(axes & 1u), int(axes >> 1 & 1u), int(axes >> 2 & 1u), 0} != 0;
        for (int k = 0; k < 3; ++k) acc[k] = Box4{};
        count = I4{};
        for (int b = 0; b < nb - 1; ++b) {
            // A lane whose bin is empty repeats its last plane (passed over, as sweep does).
            const I4 filled = binning.counts[b] != 0;
            for (int k = 0; k < 3; ++k) acc[k].extend(row[k][b]);
            count += binning.counts[b];
            const I4 rn = right_n[b + 1];
            const I4 valid = allowed & filled & (count != 0) & (rn != 0);
            if (!mask_bits<4>(valid)) continue;
            const D4 p_left = __builtin_convertvector(half_areas(acc), D4) * inv;
            const D4 p_right = __builtin_convertvector(right_area[b + 1], D4) * inv;
            const D4 cost = cost_tri * (p_left * __builtin_convertvector(count, D4) +
                                        p_right * __builtin_convertvector(rn, D4));
            using L4 = long long __attribute__((vector_size(32)));
            const L4 better = (cost < best) & __builtin_convertvector(valid, L4);
            best = better ? cost : best;
            best_left = better ? p_left : best_left;
            best_right = better ? p_right : best_right;
            best_bin = __builtin_convertvector(better, I4) ? I4{} + b : best_bin;
        }
        Candidate c;
        for (int k = 0; k < 3; ++k)
            if (best_bin[k] >= 0 && best[k] < c.cost) c = {k, best_bin[k], best[k], best_left[k], best_right[k]};
        return c;
    }

    // Writes the references of `from` left of the split plane to the front of the same range
    // of `to` (in order) and the others to its back (in reverse order), and gives each side's
    // centroid bounds; returns the first right index. Branch-free, into another array: which
    // side a reference goes is data, and mispredicted branches would cost more than the stores.
    static std::uint32_t partition(const PrimRef* from, PrimRef* to, std::uint32_t begin, std::uint32_t end,
                                   const BinMap& map, const Candidate& split, Box4& left_c, Box4& right_c) {
        std::uint32_t l = begin, r = end;
        const V4 inf = V4{} + kInf, neg_inf = V4{} - kInf;
        Box4 lc = left_c, rc = right_c;  // locals: no aliasing with the stores below
        const V4 plane = V4{} + map.last_in(split.bin, split.axis);
        const unsigned axis_bit = 1u << split.axis;
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& p = from[i];
            const V4 c = p.key();
            // The side as data: a mask and index arithmetic, no branch.
            const std::uint32_t left = (mask_bits<4>(c <= plane) & axis_bit) != 0;
            const std::uint32_t select = 0u - left;
            to[(l & select) | ((r - 1) & ~select)] = p;
            l += left;
            r -= 1 - left;
            const I4 side = I4{} + int(select);
            lc.extend(Box4(side ? c : inf, side ? c : neg_inf));
            rc.extend(Box4(side ? inf : c, side ? neg_inf : c));
        }
        left_c = lc;
        right_c = rc;
        return l;
    }

    // Object median along the longest centroid axis (input order breaks ties), for nodes the
    // bins cannot or may not split; gives each side's box and centroid bounds.
    static std::uint32_t median_split(PrimRef* refs, std::uint32_t begin, std::uint32_t end, const Box4& centroids,
                                      Box4& left_box, Box4& right_box, Box4& left_c, Box4& right_c) {
        const std::uint32_t mid = begin + (end - begin) / 2;
        const V4 e = centroids.hi - centroids.lo;
        const int axis = e[0] >= e[1] && e[0] >= e[2] ? 0 : (e[1] >= e[2] ? 1 : 2);
        std::nth_element(refs + begin, refs + mid, refs + end,
                         [&](const PrimRef& a, const PrimRef& b) {
                             const float ca = a.key()[axis], cb = b.key()[axis];
                             return ca < cb || (ca == cb && a.id() < b.id());
                         });
        for (std::uint32_t i = begin; i < end; ++i) {
            (i < mid ? left_box : right_box).extend(refs[i].box);
            (i < mid ? left_c : right_c).extend(refs[i].key());
        }
        return mid;
    }

private:
    static void bin_range(const PrimRef* refs, Binning& binning, const BinMap& map, std::uint32_t begin,
                          std::uint32_t end) {
        const int nb = binning.n;
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& r = refs[i];
            const I4 b = map(r.key());
            for (int k = 0; k < 3; ++k) {
                binning.boxes[k * nb + b[k]].extend(r.box);
                ++binning.counts[b[k]][k];
            }
        }
    }

    std::size_t parallel_threshold_;
};

}  // namespace bvhlab::detail
