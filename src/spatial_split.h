// The spatial split finder (the split BVH of Stich, Friedrich and Dietrich, 2009): references
// binned by the parts of their boxes in each bin of the node's box, the cheapest plane swept
// from the bins under the build's probability, and the split that clips the references across
// the plane exactly (a ReferenceSplitter) and sends a part to each side.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "bvhlab/build.h"
#include "split.h"

namespace bvhlab::detail {

// Spatial bins of up to three axes: the clipped parts of the references in each, and how many
// references start and end in each. Merging is exact, as for Binning.
struct SpatialBinning {
    int n = 0;
    unsigned axes = 0;
    std::array<Box4, 3 * kMaxBins> box;
    std::array<std::uint32_t, 3 * kMaxBins> enter, exit;
    void reset(int count, unsigned which) {
        n = count;
        axes = which;
        for (int i = 0; i < 3 * n; ++i) box[i] = Box4{}, enter[i] = exit[i] = 0;
    }
    void merge(const SpatialBinning& o) {
        for (int i = 0; i < 3 * n; ++i) {
            box[i].extend(o.box[i]);
            enter[i] += o.enter[i];
            exit[i] += o.exit[i];
        }
    }
};

// Each call reads a node's references [begin, end) from the array it is given.
class SpatialSplits {
public:
    // References clipped by `splitter`; nodes of at least `parallel_threshold` references are
    // binned in parallel.
    SpatialSplits(const ReferenceSplitter& splitter, std::size_t parallel_threshold)
        : splitter_(splitter), parallel_threshold_(parallel_threshold) {}

    // The position of plane b (between spatial bins b and b + 1) on an axis of the node's box.
    [[nodiscard]] static float plane(const Box4& box, int axis, int b, int nb) {
        return box.lo[axis] + (box.hi[axis] - box.lo[axis]) * (float(b + 1) / float(nb));
    }

    // The cheapest spatial split of the references [begin, end) in `box` with nb bins, on the
    // given axes (bits), under P.
    template <class P>
    [[nodiscard]] Candidate find(const PrimRef* refs, std::uint32_t begin, std::uint32_t end, const Box4& box, int nb,
                                 unsigned axes, const P& probability, double c_tri) const {
        for (int k = 0; k < 3; ++k)
            if (!(box.hi[k] > box.lo[k])) axes &= ~(1u << k);
        if (axes == 0) return {};
        thread_local SpatialBinning local;
        std::unique_ptr<SpatialBinning> large;
        const SpatialBinning* sb = &local;
        if (end - begin < parallel_threshold_) {
            local.reset(nb, axes);
            bin_range(refs, local, box, begin, end);
        } else {
            auto empty = std::make_unique<SpatialBinning>();
            empty->reset(nb, axes);
            large = reduce_bins(begin, end, *empty, [&](SpatialBinning& acc, std::uint32_t b, std::uint32_t e) {
                bin_range(refs, acc, box, b, e);
            });
            sb = large.get();
        }
        Candidate best;
        for (int k = 0; k < 3; ++k) {
            if (!(axes >> k & 1u)) continue;
            const std::size_t at = std::size_t(k) * nb;
            const Candidate c = cheapest_plane(
                k, nb, [&](int b) -> const Box4& { return sb->box[at + b]; }, [&](int b) { return sb->enter[at + b]; },
                [&](int b) { return sb->exit[at + b]; }, probability, c_tri);
            if (c.cost < best.cost) best = c;
        }
        return best;
    }

    // Splits the references [begin, end) of `from` at the split's plane (nb bins in `box`): those
    // wholly on one side go there, those across it are clipped to both sides. The left side's
    // nl references are written to `to` from `begin`, the right side's nr after them, with each
    // side's box and centroid bounds; false (nothing written) when the split would leave a side
    // empty or the references would not fit below `limit`.
    bool split(const PrimRef* from, PrimRef* to, std::uint32_t begin, std::uint32_t end, std::uint32_t limit,
               const Box4& box, int nb, const Candidate& split, std::uint32_t& nl, std::uint32_t& nr,
               Box4& left_box, Box4& right_box, Box4& left_c, Box4& right_c) const {
        thread_local std::vector<PrimRef> left, right;
        left.clear();
        right.clear();
        const int k = split.axis;
        const float position = plane(box, k, split.bin, nb);
        const auto add = [](std::vector<PrimRef>& side, std::uint32_t id, const Aabb& part) {
            PrimRef& r = side.emplace_back();
            r.box = Box4(part);
            set_lane_bits(r.box.lo, 3, id);
        };
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& r = from[i];
            if (r.box.hi[k] <= position) {
                left.push_back(r);
            } else if (r.box.lo[k] >= position) {
                right.push_back(r);
            } else {
                Aabb l, rr;
                splitter_(r.id(), aabb(r.box), k, position, l, rr);
                if (l.empty() && rr.empty()) {  // nothing of it in the box: keep it whole
                    left.push_back(r);
                    continue;
                }
                if (!l.empty()) add(left, r.id(), l);
                if (!rr.empty()) add(right, r.id(), rr);
            }
        }
        nl = std::uint32_t(left.size());
        nr = std::uint32_t(right.size());
        if (nl == 0 || nr == 0 || std::uint64_t(nl) + nr > limit - begin) return false;
        for (const PrimRef& r : left) left_box.extend(r.box), left_c.extend(r.key());
        for (const PrimRef& r : right) right_box.extend(r.box), right_c.extend(r.key());
        const auto mid = std::copy(left.begin(), left.end(), to + begin);
        std::copy(right.begin(), right.end(), mid);
        return true;
    }

private:
    // Chopped binning: a reference that spans several bins adds to each the part of its box
    // between the bin's planes. (Clipping the primitive itself to every bin, as Stich et al.
    // do, made the build 3x slower for 1% of the tree's cost on Sponza; the split that is made
    // clips the primitive exactly, `split`.)
    static void bin_range(const PrimRef* refs, SpatialBinning& sb, const Box4& box, std::uint32_t begin,
                          std::uint32_t end) {
        const int nb = sb.n;
        for (int k = 0; k < 3; ++k) {
            if (!(sb.axes >> k & 1u)) continue;
            const float lo = box.lo[k], scale = float(nb) / (box.hi[k] - box.lo[k]);
            Box4* bins = &sb.box[std::size_t(k) * nb];
            std::array<float, kMaxBins> planes;
            for (int b = 0; b + 1 < nb; ++b) planes[b] = plane(box, k, b, nb);
            for (std::uint32_t i = begin; i < end; ++i) {
                const PrimRef& r = refs[i];
                const int first = std::clamp(int((r.box.lo[k] - lo) * scale), 0, nb - 1);
                const int last = std::clamp(int((r.box.hi[k] - lo) * scale), first, nb - 1);
                ++sb.enter[std::size_t(k) * nb + first];
                ++sb.exit[std::size_t(k) * nb + last];
                Box4 part(xyz(r.box.lo), r.box.hi);
                for (int b = first; b <= last; ++b) {
                    Box4 slab = part;
                    if (b > first) slab.lo[k] = planes[b - 1];
                    if (b < last) slab.hi[k] = planes[b];
                    bins[b].extend(slab);
                }
            }
        }
    }

    const ReferenceSplitter& splitter_;
    std::size_t parallel_threshold_;
};

}  // namespace bvhlab::detail
