// The object split finder: references binned by their box centres on all three axes, the
// cheapest plane of an axis swept from the bins, and the partition that moves each reference to
// its side whole. The object median, for nodes whose centres cannot be binned apart.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <vector>

#include "bvhlab/lanes.h"
#include "box_probability.h"
#include "split.h"

namespace bvhlab::detail {

struct Bin {
    Box4 box;
    std::uint32_t count = 0;
};

// Bins of all three axes: axis k's bin b at bins[k * n + b] (a reference's three bins are
// written at one address each, box and count). Merging is exact (min, max, integer sums), so a
// parallel reduction gives the same bins as a sequential pass whatever the split of the work.
struct Binning {
    int n = 0;
    std::array<Bin, 3 * kMaxBins> bins;
    void reset(int count) {
        n = count;
        std::fill_n(bins.begin(), 3 * n, Bin{});
    }
    void merge(const Binning& other) {
        for (int i = 0; i < 3 * n; ++i) {
            bins[i].box.extend(other.bins[i].box);
            bins[i].count += other.bins[i].count;
        }
    }
    [[nodiscard]] const Bin& bin(int axis, int b) const { return bins[std::size_t(axis) * n + std::size_t(b)]; }
    // The counts of bin b on the three axes, one a lane (lane 3: 0).
    [[nodiscard]] I4 counts_of(int b) const {
        return I4{int(bin(0, b).count), int(bin(1, b).count), int(bin(2, b).count), 0};
    }
    // The two sides of plane `b` on `axis`: the boxes of the bins either side extended into
    // `left` and `right`; returns the references on the left.
    std::uint32_t sides(int axis, int b, Box4& left, Box4& right) const {
        std::uint32_t on_left = 0;
        for (int i = 0; i < n; ++i) {
            (i <= b ? left : right).extend(bin(axis, i).box);
            if (i <= b) on_left += bin(axis, i).count;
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
    // The transpose: x, y, z each hold one axis' extents of the three boxes.
    const V4 e01_xy = __builtin_shufflevector(e0, e1, 0, 4, 1, 5), e2_xy = __builtin_shufflevector(e2, V4{}, 0, 4, 1, 5);
    const V4 e01_z = __builtin_shufflevector(e0, e1, 2, 6, 3, 7), e2_z = __builtin_shufflevector(e2, V4{}, 2, 6, 3, 7);
    const V4 x = __builtin_shufflevector(e01_xy, e2_xy, 0, 1, 4, 5), y = __builtin_shufflevector(e01_xy, e2_xy, 2, 3, 6, 7);
    const V4 z = __builtin_shufflevector(e01_z, e2_z, 0, 1, 4, 5);
    const V4 area = x * y + y * z + z * x;
    return x >= 0.0f ? area : V4{};
}

// Four lanes widened to double and to 64-bit masks (exact conversions; one instruction each with
// AVX and AVX2, where GCC's generic conversions took a lane at a time).
using D4 = double __attribute__((vector_size(32)));
using L4 = long long __attribute__((vector_size(32)));
template <class V>  // V4 or I4
[[nodiscard]] inline D4 doubles(V v) {
#if defined(__AVX__)
    if constexpr (std::is_same_v<V, V4>) return D4(_mm256_cvtps_pd(__m128(v)));
    else return D4(_mm256_cvtepi32_pd(__m128i(v)));
#else
    return __builtin_convertvector(v, D4);
#endif
}
[[nodiscard]] inline L4 wide_mask(I4 m) {
#if defined(__AVX2__)
    return L4(_mm256_cvtepi32_epi64(__m128i(m)));
#else
    return __builtin_convertvector(m, L4);
#endif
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
        const auto count = [&](int b) { return binning.bin(axis, b).count; };
        return cheapest_plane(
            axis, binning.n, [&](int b) -> const Box4& { return binning.bin(axis, b).box; }, count, count,
            probability, c_tri);
    }

    // The cheapest plane of the axes in `axes` (bit k: axis k) under P: the cheaper axis wins,
    // the lower one on ties. Under SAH the three are swept at once (sweep_sah).
    template <class P>
    [[nodiscard]] static Candidate sweep_axes(const Binning& binning, unsigned axes, const P& probability,
                                              double c_tri) {
        if constexpr (std::is_same_v<P, SahProbability>) {
            return sweep_sah(binning, axes, probability.inv_root_area, c_tri);
        } else {
            Candidate best;
            for (int k = 0; k < 3; ++k) {
                if (!(axes >> k & 1u)) continue;
                const Candidate c = sweep(binning, k, probability, c_tri);
                if (c.cost < best.cost) best = c;
            }
            return best;
        }
    }

    // The cheapest plane of the axes in `axes` (bit k: axis k) under SAH, P = half area x
    // inv_root: all three axes swept at once, their areas and costs in vector lanes. The same
    // candidate as sweep() with SahProbability taken axis by axis, the cheaper axis winning and
    // the lower one on ties (the same operations in the same order, lane by lane).
    [[nodiscard]] static Candidate sweep_sah(const Binning& binning, unsigned axes, double inv_root, double c_tri) {
        const int nb = binning.n;
        const Bin* row[3] = {&binning.bins[0], &binning.bins[std::size_t(nb)], &binning.bins[2 * std::size_t(nb)]};
        std::array<V4, kMaxBins> right_area;
        std::array<I4, kMaxBins> right_n;
        Box4 acc[3];
        I4 count{};
        for (int b = nb - 1; b > 0; --b) {
            for (int k = 0; k < 3; ++k) acc[k].extend(row[k][b].box);
            count += binning.counts_of(b);
            right_area[b] = half_areas(acc);
            right_n[b] = count;
        }
        const D4 inv = D4{} + inv_root, cost_tri = D4{} + c_tri;
        D4 best = D4{} + kInf, best_left = D4{}, best_right = D4{}, best_bin = D4{} - 1.0;
        const I4 allowed = I4{int(axes & 1u), int(axes >> 1 & 1u), int(axes >> 2 & 1u), 0} != 0;
        for (int k = 0; k < 3; ++k) acc[k] = Box4{};
        count = I4{};
        for (int b = 0; b < nb - 1; ++b) {
            // A lane whose bin is empty repeats its last plane (passed over, as sweep does).
            const I4 here = binning.counts_of(b);
            const I4 filled = here != 0;
            for (int k = 0; k < 3; ++k) acc[k].extend(row[k][b].box);
            count += here;
            const I4 rn = right_n[b + 1];
            const I4 valid = allowed & filled & (count != 0) & (rn != 0);
            if (!mask_bits<4>(valid)) continue;
            const D4 p_left = doubles(half_areas(acc)) * inv;
            const D4 p_right = doubles(right_area[b + 1]) * inv;
            const D4 cost = cost_tri * (p_left * doubles(count) + p_right * doubles(rn));
            const L4 better = (cost < best) & wide_mask(valid);
            best = better ? cost : best;
            best_left = better ? p_left : best_left;
            best_right = better ? p_right : best_right;
            best_bin = better ? D4{} + double(b) : best_bin;
        }
        Candidate c;
        for (int k = 0; k < 3; ++k)
            if (best_bin[k] >= 0 && best[k] < c.cost) c = {k, int(best_bin[k]), best[k], best_left[k], best_right[k]};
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
        // The centres' bounds, from empty, joined to the caller's at the end (started from the
        // caller's, GCC kept them in memory through the loop).
        Box4 lc, rc;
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
        left_c.extend(lc);
        right_c.extend(rc);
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
    // Not inlined: inlined with a thread's scratch bins, GCC recomputed their thread-local
    // address for every reference. References that come in space order (most meshes' faces)
    // fall into the same bins one after another, and each bin's update waits for the last one's
    // store: a range of kInterleave references or more deals them out over kSets sets of bins
    // (the extra sets a thread's own), merged at the end, exactly (minima, maxima and counts).
    // Measured on Sponza, one thread: the tree's build 1.2x faster with four sets than with
    // one, no faster with eight.
    [[gnu::noinline]] static void bin_range(const PrimRef* refs, Binning& binning, const BinMap& map,
                                            std::uint32_t begin, std::uint32_t end) {
        const int nb = binning.n;
        Binning* more = nullptr;  // the extra sets, if any
        if (end - begin >= kInterleave) {
            more = extra_bins();
            for (int s = 0; s < kSets - 1; ++s) more[s].reset(nb);
        }
        char* bins[kSets];
        for (int s = 0; s < kSets; ++s) bins[s] = reinterpret_cast<char*>((more && s ? more[s - 1] : binning).bins.data());
        const I4 row = I4{0, nb, 2 * nb, 0};
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& r = refs[i];
            // The byte offsets of the reference's bin on each axis, all three in one vector.
            const I4 at = (map(r.key()) + row) * int(sizeof(Bin));
            char* const base = bins[(i - begin) % kSets];
            for (int k = 0; k < 3; ++k) {
                Bin& bin = *reinterpret_cast<Bin*>(base + at[k]);
                bin.box.extend(r.box);
                ++bin.count;
            }
        }
        if (more)
            for (int s = 0; s < kSets - 1; ++s) binning.merge(more[s]);
    }
    static constexpr std::uint32_t kInterleave = 256;
    static constexpr int kSets = 4;
    [[gnu::noinline]] static Binning* extra_bins() {
        thread_local Binning more[kSets - 1];
        return more;
    }

    std::size_t parallel_threshold_;
};

}  // namespace bvhlab::detail
