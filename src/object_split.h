// The object split finder: references binned by their box centres on all three axes, the
// cheapest plane of an axis swept from the bins, and the partition that moves each reference to
// its side whole. The object median, for nodes whose centres cannot be binned apart.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "split.h"

namespace bvhlab::detail {

struct Bin {
    Box4 box;
    std::uint32_t count = 0;
};

// Bins of all three axes. Merging is exact (min, max, integer sums), so a parallel reduction
// gives the same bins as a sequential pass whatever the split of the work.
struct Binning {
    int n = 0;
    std::array<Bin, 3 * kMaxBins> bins;
    void reset(int count) {
        n = count;
        for (int i = 0; i < 3 * n; ++i) bins[i] = Bin{};
    }
    void merge(const Binning& other) {
        for (int i = 0; i < 3 * n; ++i) {
            bins[i].box.extend(other.bins[i].box);
            bins[i].count += other.bins[i].count;
        }
    }
    // The two sides of plane `bin` on `axis`: the boxes of the bins either side extended into
    // `left` and `right`; returns the references on the left.
    std::uint32_t sides(int axis, int bin, Box4& left, Box4& right) const {
        const Bin* row = &bins[std::size_t(axis) * n];
        std::uint32_t on_left = 0;
        for (int b = 0; b < n; ++b) {
            (b <= bin ? left : right).extend(row[b].box);
            if (b <= bin) on_left += row[b].count;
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
    [[nodiscard]] int operator()(const V4& c, int axis) const {
        return std::clamp(int((c[axis] - origin[axis]) * scale[axis]), 0, last);
    }
};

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
        const Bin* bins = &binning.bins[std::size_t(axis) * binning.n];
        const auto count = [&](int b) { return bins[b].count; };
        return cheapest_plane(
            axis, binning.n, [&](int b) -> const Box4& { return bins[b].box; }, count, count, probability, c_tri);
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
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& p = from[i];
            const V4 c = p.key();
            const bool left = map(c, split.axis) <= split.bin;
            to[left ? l : r - 1] = p;
            l += left;
            r -= !left;
            lc.extend(Box4(left ? c : inf, left ? c : neg_inf));
            rc.extend(Box4(left ? inf : c, left ? neg_inf : c));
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
                Bin& bin = binning.bins[k * nb + b[k]];
                bin.box.extend(r.box);
                ++bin.count;
            }
        }
    }

    std::size_t parallel_threshold_;
};

}  // namespace bvhlab::detail
