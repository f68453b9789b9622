#include "bvhlab/build.h"

#include <tbb/parallel_invoke.h>
#include <tbb/parallel_reduce.h>
#include <tbb/blocked_range.h>

#include <algorithm>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "parallel.h"

namespace bvhlab {
namespace {

// Past this depth splits are object medians, so that any input gives a tree no deeper than
// kMaxSahDepth + 32 levels (the traversal stack is sized for that).
constexpr int kMaxSahDepth = 64;
constexpr std::size_t kBinningGrain = 8192;

struct Bin {
    Aabb box;
    std::uint32_t count = 0;
};

// Bins of all three axes. Merging is exact (min, max, integer sums), so a parallel reduction
// gives the same bins as a sequential pass whatever the split of the work.
struct Binning {
    std::vector<Bin> bins;  // axis-major: bins[axis * n + b]
    explicit Binning(int n) : bins(3 * std::size_t(n)) {}
    void merge(const Binning& other) {
        for (std::size_t i = 0; i < bins.size(); ++i) {
            bins[i].box.extend(other.bins[i].box);
            bins[i].count += other.bins[i].count;
        }
    }
};

// Maps a centre to its bin on each axis, relative to the node's centroid bounds.
struct BinMap {
    Vec3 origin, scale;
    int last;
    BinMap(const Aabb& centroids, int bins) : origin(centroids.lo), last(bins - 1) {
        const Vec3 e = centroids.extent();
        for (int k = 0; k < 3; ++k) scale[k] = e[k] > 0.0f ? float(bins) * (1.0f - 1e-6f) / e[k] : 0.0f;
    }
    [[nodiscard]] int operator()(const Vec3& c, int axis) const {
        const int b = int((c[axis] - origin[axis]) * scale[axis]);
        return std::clamp(b, 0, last);
    }
};

// Temporary node. The children of an interior node whose primitives split at index m live at
// 2m and 2m + 1: split indices are unique, so parallel subtrees never collide and the tree
// does not depend on the order in which tasks ran.
struct TmpNode {
    Aabb box;
    std::uint32_t begin = 0, end = 0, split = 0;  // split == 0: leaf
};

struct Split {
    int axis = -1, bin = 0;
    float cost = kInf;
    Aabb left, right;
};

class Builder {
public:
    Builder(std::span<const Aabb> boxes, std::span<const Vec3> centers, const BuildParams& params)
        : boxes_(boxes), centers_(centers), params_(params), ids_(boxes.size()), tmp_(2 * boxes.size()) {
        std::iota(ids_.begin(), ids_.end(), 0u);
    }

    Bvh run() {
        Bvh bvh;
        if (ids_.empty()) return bvh;
        Aabb box, centroids;
        for (std::size_t i = 0; i < boxes_.size(); ++i) {
            box.extend(boxes_[i]);
            centroids.extend(centers_[i]);
        }
        build(0, 0, std::uint32_t(ids_.size()), box, centroids, 0);
        flatten(bvh);
        bvh.prim_ids = std::move(ids_);
        return bvh;
    }

private:
    void build(std::uint32_t index, std::uint32_t begin, std::uint32_t end, const Aabb& box,
               const Aabb& centroids, int depth) {
        TmpNode& node = tmp_[index];
        node.box = box;
        node.begin = begin;
        node.end = end;
        const std::uint32_t n = end - begin;
        const bool fits = n <= std::uint32_t(params_.max_leaf_size);
        if (n <= std::uint32_t(params_.min_leaf_size) || (fits && params_.always_split)) return;

        const bool flat = centroids.extent().x <= 0 && centroids.extent().y <= 0 && centroids.extent().z <= 0;
        std::uint32_t mid = 0;
        Aabb left_box, right_box, left_c, right_c;
        if (!flat && depth < kMaxSahDepth) {
            const Split split = find_split(begin, end, centroids);
            const float leaf_cost = params_.costs.c_tri * float(n);
            if (fits && leaf_cost <= split.cost) return;
            if (split.axis >= 0) {
                mid = partition(begin, end, BinMap(centroids, params_.bins), split, left_c, right_c);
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
        const std::size_t nb = std::size_t(params_.bins);
        for (std::uint32_t i = begin; i < end; ++i) {
            const std::uint32_t id = ids_[i];
            const Vec3& c = centers_[id];
            const Aabb& b = boxes_[id];
            for (int k = 0; k < 3; ++k) {
                Bin& bin = binning.bins[k * nb + map(c, k)];
                bin.box.extend(b);
                ++bin.count;
            }
        }
    }

    // Best SAH split over all axes; cost is relative to the node's own hit probability:
    // 2 C_box (the two child-box tests) + C_tri (A_L n_L + A_R n_R) / A.
    Split find_split(std::uint32_t begin, std::uint32_t end, const Aabb& centroids) const {
        const int nb = params_.bins;
        const BinMap map(centroids, nb);
        // Small nodes are the many: they reuse one thread's scratch instead of allocating.
        // (A thread waiting in parallel_reduce may run another node's task, so the large
        // nodes' bins are not the scratch.)
        thread_local Binning scratch(0);
        Binning large(0);
        const bool parallel = end - begin >= params_.parallel_threshold;
        if (parallel) {
            large = tbb::parallel_reduce(
                tbb::blocked_range<std::uint32_t>(begin, end, kBinningGrain), Binning(nb),
                [&](const tbb::blocked_range<std::uint32_t>& r, Binning acc) {
                    bin_range(acc, map, r.begin(), r.end());
                    return acc;
                },
                [](Binning a, const Binning& b) {
                    a.merge(b);
                    return a;
                });
        } else {
            scratch.bins.assign(3 * std::size_t(nb), Bin{});
            bin_range(scratch, map, begin, end);
        }
        const Binning& binning = parallel ? large : scratch;
        thread_local std::vector<float> right_cost;
        thread_local std::vector<Aabb> right_boxes;
        right_cost.resize(nb);
        right_boxes.resize(nb);

        Split best;
        Aabb parent;
        for (int b = 0; b < nb; ++b) parent.extend(binning.bins[b].box);
        const float inv_area = 1.0f / std::max(parent.half_area(), std::numeric_limits<float>::min());
        for (int k = 0; k < 3; ++k) {
            if (!(centroids.extent()[k] > 0.0f)) continue;
            const Bin* bins = &binning.bins[std::size_t(k) * nb];
            Aabb acc;
            std::uint32_t count = 0;
            for (int b = nb - 1; b > 0; --b) {
                acc.extend(bins[b].box);
                count += bins[b].count;
                right_cost[b] = acc.half_area() * float(count);
                right_boxes[b] = acc;
            }
            acc = Aabb{};
            count = 0;
            for (int b = 0; b < nb - 1; ++b) {
                acc.extend(bins[b].box);
                count += bins[b].count;
                if (count == 0 || count == end - begin) continue;
                const float cost = 2.0f * params_.costs.c_box +
                                   params_.costs.c_tri * (acc.half_area() * float(count) + right_cost[b + 1]) * inv_area;
                if (cost < best.cost) {
                    best.cost = cost;
                    best.axis = k;
                    best.bin = b;
                    best.left = acc;
                    best.right = right_boxes[b + 1];
                }
            }
        }
        return best;
    }

    // Moves the primitives left of the split plane to the front; returns the first right index.
    std::uint32_t partition(std::uint32_t begin, std::uint32_t end, const BinMap& map, const Split& split,
                            Aabb& left_c, Aabb& right_c) {
        std::uint32_t i = begin, j = end;
        auto goes_left = [&](std::uint32_t id) { return map(centers_[id], split.axis) <= split.bin; };
        while (true) {
            while (i < j && goes_left(ids_[i])) left_c.extend(centers_[ids_[i++]]);
            while (i < j && !goes_left(ids_[j - 1])) right_c.extend(centers_[ids_[--j]]);
            if (i >= j) break;
            std::swap(ids_[i], ids_[j - 1]);
        }
        return i;
    }

    // Object median along the longest centroid axis (input order breaks ties), for nodes SAH
    // cannot or may not split.
    std::uint32_t median_split(std::uint32_t begin, std::uint32_t end, const Aabb& centroids, Aabb& left_box,
                               Aabb& right_box, Aabb& left_c, Aabb& right_c) {
        const std::uint32_t mid = begin + (end - begin) / 2;
        const int axis = centroids.largest_axis();
        std::nth_element(ids_.begin() + begin, ids_.begin() + mid, ids_.begin() + end,
                         [&](std::uint32_t a, std::uint32_t b) {
                             const float ca = centers_[a][axis], cb = centers_[b][axis];
                             return ca < cb || (ca == cb && a < b);
                         });
        for (std::uint32_t i = begin; i < end; ++i) {
            const std::uint32_t id = ids_[i];
            (i < mid ? left_box : right_box).extend(boxes_[id]);
            (i < mid ? left_c : right_c).extend(centers_[id]);
        }
        return mid;
    }

    // Lays the temporary tree out depth first: each sibling pair is emitted when its parent
    // is reached, so a left subtree follows its pair directly.
    void flatten(Bvh& bvh) const {
        auto& out = bvh.nodes;
        out.reserve(tmp_.size());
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
            node.lo = t.box.lo;
            node.hi = t.box.hi;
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

    std::span<const Aabb> boxes_;
    std::span<const Vec3> centers_;
    const BuildParams& params_;
    std::vector<std::uint32_t> ids_;
    std::vector<TmpNode> tmp_;
};

}  // namespace

Bvh build_sah(std::span<const Aabb> boxes, std::span<const Vec3> centers, const BuildParams& params, int threads) {
    params.validate();
    if (boxes.size() != centers.size()) throw std::invalid_argument("build_sah: boxes and centers differ in length");
    if (boxes.size() >= (std::size_t(1) << 31)) throw std::invalid_argument("build_sah: too many primitives");
    Bvh bvh;
    detail::run_with_threads(threads, [&] { bvh = Builder(boxes, centers, params).run(); });
    return bvh;
}

}  // namespace bvhlab
