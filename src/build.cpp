#include "bvhlab/build.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <limits>
#include <memory>
#include <utility>
#include <stdexcept>
#include <vector>

#include "parallel.h"
#include "simd.h"

namespace bvhlab {
namespace {

// Past this depth splits are object medians, so that any input gives a tree no deeper than
// kMaxSahDepth + 32 levels (the traversal stack is sized for that).
constexpr int kMaxSahDepth = 64;
constexpr std::size_t kBinningGrain = 8192;
constexpr int kMaxBins = 256;

// A primitive as the builder moves it: its box, with its index in the spare lane of `lo`
// (never used in arithmetic). Partitioning moves these 32 bytes, so binning reads memory in
// order. The split key is lo + hi, twice the box centre.
struct PrimRef {
    Box4 box;
    [[nodiscard]] std::uint32_t id() const { return lane_bits(box.lo, 3); }
    [[nodiscard]] V4 key() const { return xyz(box.lo) + box.hi; }
};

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

// Bins per axis for a node of n primitives: fewer for small nodes, whose sweeps would
// otherwise cost more than their binning.
int bins_for(std::uint32_t n, int bins) { return std::clamp(int(n) / 4, std::min(bins, 4), bins); }

// Temporary node. The children of an interior node whose primitives split at index m live at
// 2m and 2m + 1: split indices are unique, so parallel subtrees never collide and the tree
// does not depend on the order in which tasks ran.
// Trivially constructible: the 2n slots are allocated uninitialised, and only reached ones written.
struct TmpNode {
    V4 lo, hi;
    std::uint32_t begin, end, split;  // split == 0: leaf
};

struct Split {
    int axis = -1, bin = 0, bins = 0;
    float cost = kInf;
    Box4 left, right;
};

class Builder {
public:
    Builder(std::span<const Aabb> boxes, const BuildParams& params)
        : params_(params), refs_(boxes.size()), tmp_(std::make_unique_for_overwrite<TmpNode[]>(2 * boxes.size())) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, boxes.size(), kBinningGrain), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                refs_[i].box = Box4(boxes[i]);
                set_lane_bits(refs_[i].box.lo, 3, std::uint32_t(i));
            }
        });
    }

    Bvh run() {
        Bvh bvh;
        if (refs_.empty()) return bvh;
        using Bounds = std::pair<Box4, Box4>;  // of the boxes, of the centres (exact merge)
        const auto [box, centroids] = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, refs_.size(), kBinningGrain), Bounds{},
            [&](const auto& r, Bounds acc) {
                for (std::size_t i = r.begin(); i < r.end(); ++i) {
                    acc.first.extend(refs_[i].box);
                    acc.second.extend(refs_[i].key());
                }
                return acc;
            },
            [](Bounds a, const Bounds& b) {
                a.first.extend(b.first);
                a.second.extend(b.second);
                return a;
            });
        build(0, 0, std::uint32_t(refs_.size()), box, centroids, 0);
        flatten(bvh);
        bvh.prim_ids.resize(refs_.size());
        for (std::size_t i = 0; i < refs_.size(); ++i) bvh.prim_ids[i] = refs_[i].id();
        return bvh;
    }

private:
    void build(std::uint32_t index, std::uint32_t begin, std::uint32_t end, const Box4& box, const Box4& centroids,
               int depth) {
        TmpNode& node = tmp_[index];
        node.lo = box.lo;
        node.hi = box.hi;
        node.begin = begin;
        node.end = end;
        node.split = 0;
        const std::uint32_t n = end - begin;
        const bool fits = n <= std::uint32_t(params_.max_leaf_size);
        if (n <= std::uint32_t(params_.min_leaf_size) || (fits && params_.always_split)) return;

        const V4 spread = centroids.hi - centroids.lo;
        const bool flat = !(spread[0] > 0.0f || spread[1] > 0.0f || spread[2] > 0.0f);
        std::uint32_t mid = 0;
        Box4 left_box, right_box, left_c, right_c;
        if (!flat && depth < kMaxSahDepth) {
            const Split split = find_split(begin, end, box, centroids);
            const float leaf_cost = params_.costs.c_tri * float(n);
            if (fits && leaf_cost <= split.cost) return;
            if (split.axis >= 0) {
                mid = partition(begin, end, BinMap(centroids, split.bins), split, left_c, right_c);
                left_box = split.left;
                right_box = split.right;
            }
        } else if (fits) {
            return;
        }
        if (mid == 0) mid = median_split(begin, end, centroids, left_box, right_box, left_c, right_c);

        node.split = mid;
        auto left = [&] { build(2 * mid, begin, mid, left_box, left_c, depth + 1); };
        auto right = [&] { build(2 * mid + 1, mid, end, right_box, right_c, depth + 1); };
        if (n >= params_.parallel_threshold) {
            tbb::parallel_invoke(left, right);
        } else {
            left();
            right();
        }
    }

    void bin_range(Binning& binning, const BinMap& map, std::uint32_t begin, std::uint32_t end) const {
        const int nb = binning.n;
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& r = refs_[i];
            const I4 b = map(r.key());
            for (int k = 0; k < 3; ++k) {
                Bin& bin = binning.bins[k * nb + b[k]];
                bin.box.extend(r.box);
                ++bin.count;
            }
        }
    }

    // Best SAH split over all axes; cost is relative to the node's own hit probability:
    // 2 C_box (the two child-box tests) + C_tri (A_L n_L + A_R n_R) / A.
    Split find_split(std::uint32_t begin, std::uint32_t end, const Box4& box, const Box4& centroids) const {
        const std::uint32_t n = end - begin;
        const int nb = bins_for(n, params_.bins);
        const BinMap map(centroids, nb);
        // Small nodes are the many: they reuse one thread's scratch. (A thread waiting in
        // parallel_reduce may run another node's task, so large nodes' bins are not the scratch.)
        thread_local Binning scratch;
        std::unique_ptr<Binning> large;
        const Binning* binning = &scratch;
        if (n >= params_.parallel_threshold) {
            auto identity = std::make_unique<Binning>();
            identity->reset(nb);
            large = std::make_unique<Binning>(tbb::parallel_reduce(
                tbb::blocked_range<std::uint32_t>(begin, end, kBinningGrain), *identity,
                [&](const tbb::blocked_range<std::uint32_t>& r, Binning acc) {
                    bin_range(acc, map, r.begin(), r.end());
                    return acc;
                },
                [](Binning a, const Binning& b) {
                    a.merge(b);
                    return a;
                }));
            binning = large.get();
        } else {
            scratch.reset(nb);
            bin_range(scratch, map, begin, end);
        }

        Split best;
        best.bins = nb;
        const float inv_area = 1.0f / std::max(box.half_area(), std::numeric_limits<float>::min());
        std::array<float, kMaxBins> right_cost;  // A_R n_R of the bins right of each plane
        const V4 spread = centroids.hi - centroids.lo;
        for (int k = 0; k < 3; ++k) {
            if (!(spread[k] > 0.0f)) continue;
            const Bin* bins = &binning->bins[std::size_t(k) * nb];
            Box4 acc;
            std::uint32_t count = 0;
            for (int b = nb - 1; b > 0; --b) {
                acc.extend(bins[b].box);
                count += bins[b].count;
                right_cost[b] = acc.half_area() * float(count);
            }
            acc = Box4{};
            count = 0;
            for (int b = 0; b < nb - 1; ++b) {
                acc.extend(bins[b].box);
                count += bins[b].count;
                if (count == 0 || count == n) continue;
                const float cost = 2.0f * params_.costs.c_box +
                                   params_.costs.c_tri * (acc.half_area() * float(count) + right_cost[b + 1]) * inv_area;
                if (cost < best.cost) {
                    best.cost = cost;
                    best.axis = k;
                    best.bin = b;
                }
            }
        }
        if (best.axis >= 0) {
            const Bin* bins = &binning->bins[std::size_t(best.axis) * nb];
            for (int b = 0; b < nb; ++b) (b <= best.bin ? best.left : best.right).extend(bins[b].box);
        }
        return best;
    }

    // Moves the primitives left of the split plane to the front (in order) and the others to
    // the back (in reverse order); returns the first right index. Branch-free, through a scratch
    // buffer: which side a primitive goes is data, and mispredicted branches would cost more
    // than the copy.
    std::uint32_t partition(std::uint32_t begin, std::uint32_t end, const BinMap& map, const Split& split,
                            Box4& left_c, Box4& right_c) {
        thread_local std::vector<PrimRef> scratch;
        scratch.resize(std::max<std::size_t>(scratch.size(), end - begin));
        std::uint32_t l = 0, r = end - begin;
        const V4 inf = V4{} + kInf, neg_inf = V4{} - kInf;
        Box4 lc = left_c, rc = right_c;  // locals: no aliasing with the stores below
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& p = refs_[i];
            const V4 c = p.key();
            const bool left = map(c, split.axis) <= split.bin;
            scratch[left ? l : r - 1] = p;
            l += left;
            r -= !left;
            lc.extend(Box4(left ? c : inf, left ? c : neg_inf));
            rc.extend(Box4(left ? inf : c, left ? neg_inf : c));
        }
        left_c = lc;
        right_c = rc;
        std::copy(scratch.begin(), scratch.begin() + (end - begin), refs_.begin() + begin);
        return begin + l;
    }

    // Object median along the longest centroid axis (input order breaks ties), for nodes SAH
    // cannot or may not split.
    std::uint32_t median_split(std::uint32_t begin, std::uint32_t end, const Box4& centroids, Box4& left_box,
                               Box4& right_box, Box4& left_c, Box4& right_c) {
        const std::uint32_t mid = begin + (end - begin) / 2;
        const V4 e = centroids.hi - centroids.lo;
        const int axis = e[0] >= e[1] && e[0] >= e[2] ? 0 : (e[1] >= e[2] ? 1 : 2);
        std::nth_element(refs_.begin() + begin, refs_.begin() + mid, refs_.begin() + end,
                         [&](const PrimRef& a, const PrimRef& b) {
                             const float ca = a.key()[axis], cb = b.key()[axis];
                             return ca < cb || (ca == cb && a.id() < b.id());
                         });
        for (std::uint32_t i = begin; i < end; ++i) {
            (i < mid ? left_box : right_box).extend(refs_[i].box);
            (i < mid ? left_c : right_c).extend(refs_[i].key());
        }
        return mid;
    }

    // Lays the temporary tree out depth first: each sibling pair is emitted when its parent
    // is reached, so a left subtree follows its pair directly.
    void flatten(Bvh& bvh) const {
        auto& out = bvh.nodes;
        out.reserve(2 * refs_.size());
        out.resize(2);
        struct Item {
            std::uint32_t tmp, out;
        };
        std::vector<Item> stack{{0, 0}};
        while (!stack.empty()) {
            const Item item = stack.back();
            stack.pop_back();
            const TmpNode& t = tmp_[item.tmp];
            Node& node = out[item.out];
            node.lo = {t.lo[0], t.lo[1], t.lo[2]};
            node.hi = {t.hi[0], t.hi[1], t.hi[2]};
            if (t.split == 0) {
                node.first = t.begin;
                node.count = t.end - t.begin;
                continue;
            }
            const auto pair = std::uint32_t(out.size());
            node.first = pair;
            node.count = 0;
            out.resize(out.size() + 2);  // invalidates `node`
            stack.push_back({2 * t.split + 1, pair + 1});
            stack.push_back({2 * t.split, pair});
        }
    }

    const BuildParams& params_;
    std::vector<PrimRef> refs_;
    std::unique_ptr<TmpNode[]> tmp_;
};

}  // namespace

Bvh build_sah(std::span<const Aabb> boxes, const BuildParams& params, int threads) {
    params.validate();
    if (boxes.size() >= (std::size_t(1) << 31)) throw std::invalid_argument("build_sah: too many primitives");
    Bvh bvh;
    detail::run_with_threads(threads, [&] { bvh = Builder(boxes, params).run(); });
    return bvh;
}

}  // namespace bvhlab
