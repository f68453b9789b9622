#include "bvhlab/build.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <memory>
#include <optional>
#include <stdexcept>
#include <utility>
#include <vector>

#include "bvhlab/paper.h"
#include "bvhlab/reinsert.h"
#include "bvhlab/traverse.h"
#include "box_probability.h"
#include "object_split.h"
#include "parallel.h"
#include "scratch.h"
#include "spatial_split.h"
#include "split.h"

namespace bvhlab {
namespace {

using detail::aabb;
using detail::AreaProbability;
using detail::BinMap;
using detail::Binning;
using detail::Candidate;
using detail::FunctionProbability;
using detail::kBinningGrain;
using detail::kMaxBins;
using detail::PrimRef;
using detail::SahProbability;

// Temporary node. The children of an interior node whose primitives split at index m live at
// 2m and 2m + 1: split indices are unique, so parallel subtrees never collide and the tree
// does not depend on the order in which tasks ran.
// Trivially constructible: the 2n slots are allocated uninitialised, and only reached ones written.
struct TmpNode {
    V4 lo, hi;
    std::uint32_t begin, end, split;  // split == 0: leaf
    std::uint32_t interior;           // interior nodes in the subtree, itself included (the layout's ranks)
};

struct NodeRecord {
    SplitStrategy strategy = SplitStrategy::leaf;
    int orientations_tried = 0;
    Candidate split;
    double p_father = -1;  // < 0: not computed
    double seconds = 0;
};

class Clock {
public:
#ifdef BVHLAB_NODE_TIMINGS
    Clock() : start_(std::chrono::steady_clock::now()) {}
    [[nodiscard]] double seconds() const {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    }

private:
    std::chrono::steady_clock::time_point start_;
#else
    [[nodiscard]] double seconds() const { return 0; }  // per-node timings are compiled out
#endif
};

// The recursion: at each node the object split finder's plane, weighed against the spatial
// split finder's (where spatial splits are on and the object split's children overlap), the
// object median where the centres cannot be binned apart, and the leaf where no split pays.
template <class Probability>
class Builder {
public:
    Builder(std::span<const Aabb> boxes, const BuildParams& params, const InfluenceArea* area, Probability probability,
            bool record, const ReferenceSplitter* splitter)
        : params_(params), area_(area), probability_(probability),
          splitter_(params.spatial_splits ? splitter : nullptr), primitives_(boxes.size()),
          refs_(capacity(boxes.size(), params, splitter_)), other_(refs_.size()), tmp_(2 * refs_.size()),
          objects_(params.parallel_threshold) {
        if (splitter_) spatial_.emplace(*splitter_, params.parallel_threshold);
        if (record) records_.resize(2 * refs_.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, boxes.size(), kBinningGrain), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                refs_[i].box = Box4(boxes[i]);
                set_lane_bits(refs_[i].box.lo, 3, std::uint32_t(i));
            }
        });
    }

    Bvh run(const Box4& box, const Box4& centroids, BuildObserver* observer) {
        Bvh bvh;
        root_p_ = probability_(box);
        build(0, 0, std::uint32_t(primitives_), std::uint32_t(refs_.size()), box, centroids, 0, false);
        flatten(bvh, observer);
        if (observer) observer->on_finish(bvh);
        return bvh;
    }

private:
    // Reference slots: one per primitive, and the budget's for duplicates.
    static std::size_t capacity(std::size_t n, const BuildParams& params, const ReferenceSplitter* splitter) {
        return n + (splitter ? std::size_t(double(params.reference_budget) * double(n)) : 0);
    }

    struct Choice {
        Candidate split;
        SplitStrategy strategy = SplitStrategy::heuristic;
        int tried = 0;
    };

    // Node `index` over the references [begin, end) of refs_ (of other_ where `in_other`),
    // with room for its subtree's duplicated references up to `limit` (spatial splits; without
    // them limit == end). A split writes the children's references into the other array (no
    // copy back), so the references pass from one array to the other down the tree; a leaf's
    // end in refs_, which the layout reads.
    void build(std::uint32_t index, std::uint32_t begin, std::uint32_t end, std::uint32_t limit, const Box4& box,
               const Box4& centroids, int depth, bool in_other) {
        if (!split(index, begin, end, limit, box, centroids, depth, in_other) && in_other)
            std::copy(other_.begin() + begin, other_.begin() + end, refs_.begin() + begin);
    }

    // Splits node `index` and builds its children; false where it stays a leaf.
    bool split(std::uint32_t index, std::uint32_t begin, std::uint32_t end, std::uint32_t limit, const Box4& box,
               const Box4& centroids, int depth, bool in_other) {
        const Clock clock;
        TmpNode& node = tmp_[index];
        node.lo = box.lo;
        node.hi = box.hi;
        node.begin = begin;
        node.end = end;
        node.split = 0;
        node.interior = 0;
        const std::uint32_t n = end - begin;
        if (n <= std::uint32_t(params_.max_triangles_per_leaf) || depth >= params_.max_levels) return false;

        const double p_father = probability_(box);
        if (!records_.empty()) records_[index].p_father = p_father;
        const CostConstants& costs = params_.costs;
        const double c_tri = costs.c_tri;
        if ((params_.max_leaf_cost > 0 && costs.leaf(n, p_father) <= params_.max_leaf_cost) ||
            (params_.max_leaf_area > 0 && 2 * box.half_area() <= params_.max_leaf_area) ||
            (params_.max_leaf_hit_probability > 0 && p_father <= params_.max_leaf_hit_probability))
            return false;

        const bool fits = n <= std::uint32_t(params_.max_leaf_size);
        // A split is worth making unless the node fits a leaf that costs no more.
        const auto worth = [&](double split_cost) {
            return params_.always_split || !fits || costs.leaf(n, p_father) > costs.interior(2, p_father) + split_cost;
        };
        PrimRef* const refs = in_other ? other_.data() : refs_.data();
        PrimRef* const out = in_other ? refs_.data() : other_.data();
        bool children_in_other = !in_other;  // where a split writes the children's references
        const V4 spread = centroids.hi - centroids.lo;
        const int nb = detail::bins_for(n, params_.bins);
        Box4 left_box, right_box, left_c, right_c;
        Choice choice;
        std::optional<BinMap> map;
        const Binning* binning = nullptr;
        thread_local Binning scratch;
        std::unique_ptr<Binning> large;
        if (spread[0] > 0.0f || spread[1] > 0.0f || spread[2] > 0.0f) {
            map.emplace(centroids, nb);
            binning = &objects_.bin(refs, begin, end, *map, scratch, large);
            choice = choose(*binning, n, box, spread, p_father, depth);
            if (choice.split.valid()) (void)binning->sides(choice.split.axis, choice.split.bin, left_box, right_box);
        }
        const bool object = choice.split.valid();
        const double object_cost = object ? choice.split.cost : kInf;
        std::uint32_t right = 0, nl = 0, nr = 0;  // where the right child's references start; the counts
        // Spatial splits where there is room for duplicates, and the object split (if any) is the
        // heuristic's and its children overlap.
        const bool try_spatial =
            spatial_ && limit - begin > n &&
            (!object || (choice.strategy == SplitStrategy::heuristic && overlapping(left_box, right_box)));
        if (try_spatial) {
            const unsigned axes = !object || params_.orientation == Orientation::all ? 7u : 1u << choice.split.axis;
            const Candidate spatial = spatial_->find(refs, begin, end, box, nb, axes, probability_, c_tri);
            if (spatial.valid() && spatial.cost < object_cost) {
                if (!worth(spatial.cost)) return false;
                Box4 sl, sr, slc, src;
                if (spatial_->split(refs, out, begin, end, limit, box, nb, spatial, nl, nr, sl, sr, slc, src)) {
                    right = place_right(out, begin, begin + nl, begin + nl + nr, limit);
                    choice = {spatial, SplitStrategy::spatial, choice.tried};
                    left_box = sl, right_box = sr, left_c = slc, right_c = src;
                }
            }
        }
        if (right == 0 && object) {
            if (!worth(object_cost)) return false;
            const std::uint32_t mid =
                detail::ObjectSplits::partition(refs, out, begin, end, *map, choice.split, left_c, right_c);
            right = place_right(out, begin, mid, end, limit);
            nl = mid - begin, nr = end - mid;
        }
        if (right == 0) {  // the centroids cannot be told apart
            if (fits) return false;
            choice = {};
            choice.strategy = SplitStrategy::median;
            left_box = right_box = left_c = right_c = Box4{};
            const std::uint32_t mid =
                detail::ObjectSplits::median_split(refs, begin, end, centroids, left_box, right_box, left_c, right_c);
            right = place_right(refs, begin, mid, end, limit);  // in place
            children_in_other = in_other;
            nl = mid - begin, nr = end - mid;
        }
        node.split = right;
        if (!records_.empty()) {
            NodeRecord& r = records_[index];
            r.strategy = choice.strategy;
            r.orientations_tried = choice.tried;
            r.split = choice.split;
            if (choice.strategy == SplitStrategy::median) {
                r.split.p_left = probability_(left_box);
                r.split.p_right = probability_(right_box);
                r.split.cost = c_tri * (r.split.p_left * nl + r.split.p_right * nr);
            }
            r.seconds = clock.seconds();
        }

        auto build_left = [&] {
            build(2 * right, begin, begin + nl, right, left_box, left_c, depth + 1, children_in_other);
        };
        auto build_right = [&] {
            build(2 * right + 1, right, right + nr, limit, right_box, right_c, depth + 1, children_in_other);
        };
        if (n >= params_.parallel_threshold) {
            tbb::parallel_invoke(build_left, build_right);
        } else {
            build_left();
            build_right();
        }
        node.interior = 1 + tmp_[2 * right].interior + tmp_[2 * right + 1].interior;
        return true;
    }

    // Whether an object split's children overlap enough for spatial splits to be weighed: P of
    // their boxes' intersection over P of the root above spatial_alpha.
    bool overlapping(const Box4& a, const Box4& b) const {
        const Box4 both(vmax(a.lo, b.lo), vmin(a.hi, b.hi));
        for (int k = 0; k < 3; ++k)
            if (!(both.lo[k] <= both.hi[k])) return false;
        return probability_(both) > double(params_.spatial_alpha) * root_p_;
    }

    // The right child's references [mid, end) moved up so that each child has room for its
    // share of the free slots up to `limit` (in proportion to its references); returns where
    // they start. No move without spatial splits. Every interior node's right child starts at
    // a different slot, so the children's temporary indices (2 right, 2 right + 1) are unique.
    static std::uint32_t place_right(PrimRef* refs, std::uint32_t begin, std::uint32_t mid, std::uint32_t end,
                                     std::uint32_t limit) {
        const std::uint64_t nl = mid - begin, n = end - begin, spare = (limit - begin) - n;
        const auto right = std::uint32_t(mid + spare * nl / n);
        if (right != mid) std::copy_backward(refs + mid, refs + end, refs + (right + (end - mid)));
        return right;
    }

    // The orientation loop of SPFH and LSPH, with the fallback.
    Choice choose(const Binning& binning, std::uint32_t n, const Box4& box, const V4& spread, double p_father,
                  int depth) const {
        const double c_tri = params_.costs.c_tri;
        const auto sweep = [&](int axis, const auto& probability) {
            return detail::ObjectSplits::sweep(binning, axis, probability, c_tri);
        };
        Choice choice;
        // A node no ray of the distribution reaches (P = 0 under PAH or a custom P, such as
        // P_reach behind the first hits) gives every split the same cost: SAH tells them apart.
        const bool blind = params_.heuristic != Heuristic::sah && !(p_father > 0);
        if (depth < params_.max_non_fallback_levels && !blind) {
            if (params_.orientation == Orientation::all) {
                unsigned axes = 0;
                for (int k = 0; k < 3; ++k)
                    if (spread[k] > 0.0f) axes |= 1u << k, ++choice.tried;
                choice.split = detail::ObjectSplits::sweep_axes(binning, axes, probability_, c_tri);
                if (choice.split.valid()) return choice;
            } else {
                std::array<double, 3> quality;
                const auto order = split_orientations(params_.orientation, aabb(box), area_, quality);
                for (int i = 0; i < 3; ++i) {
                    const int k = order[i];
                    if (!(spread[k] > 0.0f)) continue;
                    ++choice.tried;
                    const Candidate c = sweep(k, probability_);
                    if (c.cost < choice.split.cost) choice.split = c;
                    if (!choice.split.valid()) continue;
                    const double q = (choice.split.p_left + choice.split.p_right) / p_father;
                    if (q <= params_.excellent_children_father_hit_probability_ratio) return choice;
                    int next = i + 1;
                    while (next < 3 && !(spread[order[next]] > 0.0f)) ++next;
                    if (next < 3 && quality[order[next]] >= params_.split_plane_quality_threshold) continue;
                    if (q <= params_.acceptable_children_father_hit_probability_ratio) return choice;
                    break;
                }
            }
        }
        // Fallback: SAH on the longest axis that can be split.
        const V4 e = box.hi - box.lo;
        std::array<int, 3> axes = {0, 1, 2};
        std::stable_sort(axes.begin(), axes.end(), [&](int a, int b) { return e[a] > e[b]; });
        const SahProbability sah{1.0 / std::max(double(box.half_area()), 1e-300)};
        choice.strategy = SplitStrategy::fallback;
        choice.split = {};
        for (const int k : axes) {
            if (!(spread[k] > 0.0f)) continue;
            choice.split = sweep(k, sah);
            if (!choice.split.valid()) continue;
            // Costs and probabilities are reported under the build's heuristic.
            Box4 l, r;
            const std::uint32_t nl = binning.sides(k, choice.split.bin, l, r);
            choice.split.p_left = probability_(l);
            choice.split.p_right = probability_(r);
            choice.split.cost = c_tri * (choice.split.p_left * nl + choice.split.p_right * (n - nl));
            break;
        }
        return choice;
    }

    // Lays the temporary tree out depth first: each sibling pair is emitted when its parent
    // is reached, so a left subtree follows its pair directly, and the leaves' primitives in
    // leaf order. The observer hears of each node here, in that order.
    void flatten(Bvh& bvh, BuildObserver* observer) const {
        if (!observer && refs_.size() == primitives_) {
            flatten_in_parallel(bvh);
            return;
        }
        auto& out = bvh.nodes;
        out.reserve(2 * refs_.size());
        bvh.prim_ids.reserve(primitives_);
        out.resize(2);
        struct Item {
            std::uint32_t tmp, out;
            int depth;
        };
        std::vector<Item> stack{{0, 0, 0}};
        while (!stack.empty()) {
            const Item item = stack.back();
            stack.pop_back();
            const TmpNode& t = tmp_[item.tmp];
            Node& node = out[item.out];
            set_box(node, t);
            if (observer) observer->on_node(info(item.tmp, item.out, item.depth));
            if (t.split == 0) {
                node.first = std::uint32_t(bvh.prim_ids.size());
                node.count = t.end - t.begin;
                for (std::uint32_t i = t.begin; i < t.end; ++i) bvh.prim_ids.push_back(refs_[i].id());
                continue;
            }
            const auto pair = std::uint32_t(out.size());
            node.first = pair;
            node.count = 0;
            out.resize(out.size() + 2);  // invalidates `node`
            stack.push_back({2 * t.split + 1, pair + 1, item.depth + 1});
            stack.push_back({2 * t.split, pair, item.depth + 1});
        }
    }

    // The same layout in parallel, where the leaves tile the references in order (no slots for
    // duplicates: each leaf's primitives are its own slots). Interior nodes are reached in
    // preorder, so the pair of the one of rank r lies at 2 + 2r, and a subtree's ranks follow
    // its root's (TmpNode::interior counts them).
    void flatten_in_parallel(Bvh& bvh) const {
        bvh.nodes.resize(2 + 2 * std::size_t(tmp_[0].interior));
        bvh.prim_ids.resize(primitives_);
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, primitives_, kBinningGrain), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) bvh.prim_ids[i] = refs_[i].id();
        });
        lay_out(bvh.nodes.data(), 0, 0, 0);
    }
    void lay_out(Node* out, std::uint32_t tmp, std::uint32_t at, std::uint32_t rank) const {
        const TmpNode& t = tmp_[tmp];
        Node& node = out[at];
        set_box(node, t);
        if (t.split == 0) {
            node.first = t.begin;
            node.count = t.end - t.begin;
            return;
        }
        const std::uint32_t pair = 2 + 2 * rank, left = 2 * t.split, right = left + 1;
        node.first = pair;
        node.count = 0;
        const auto left_subtree = [&] { lay_out(out, left, pair, rank + 1); };
        const auto right_subtree = [&] { lay_out(out, right, pair + 1, rank + 1 + tmp_[left].interior); };
        if (t.interior >= kParallelLayout) {
            tbb::parallel_invoke(left_subtree, right_subtree);
        } else {
            left_subtree();
            right_subtree();
        }
    }
    static constexpr std::uint32_t kParallelLayout = 1024;  // interior nodes of a subtree laid out in parallel
    static void set_box(Node& node, const TmpNode& t) {
        node.lo = {t.lo[0], t.lo[1], t.lo[2]};
        node.hi = {t.hi[0], t.hi[1], t.hi[2]};
    }

    NodeInfo info(std::uint32_t tmp, std::uint32_t index, int depth) const {
        const TmpNode& t = tmp_[tmp];
        NodeInfo i;
        i.index = index;
        i.depth = depth;
        i.bounds = aabb(Box4(t.lo, t.hi));
        i.count = t.end - t.begin;
        i.leaf = t.split == 0;
        if (records_.empty()) return i;
        const NodeRecord& r = records_[tmp];
        i.p_father = r.p_father >= 0 ? r.p_father : probability_(Box4(t.lo, t.hi));
        if (i.leaf) return i;
        i.strategy = r.strategy;
        i.orientations_tried = r.orientations_tried;
        i.axis = r.split.axis;
        i.bin = r.split.bin;
        i.split_cost = r.split.cost;
        i.p_left = r.split.p_left;
        i.p_right = r.split.p_right;
        i.seconds = r.seconds;
        return i;
    }

    const BuildParams& params_;
    const InfluenceArea* area_;
    Probability probability_;
    const ReferenceSplitter* splitter_;  // with spatial splits
    std::size_t primitives_;
    double root_p_ = 0;
    detail::ScratchArray<PrimRef> refs_;  // in leaf ranges, with free slots between them (spatial splits)
    detail::ScratchArray<PrimRef> other_;  // the array a split writes into where the node's are in refs_ (build)
    detail::ScratchArray<TmpNode> tmp_;
    detail::ObjectSplits objects_;
    std::optional<detail::SpatialSplits> spatial_;  // with spatial splits
    std::vector<NodeRecord> records_;  // by temporary index, when an observer listens
};

// Keeps what the builder says of each node, to tell an observer of the tree after the
// optimisation: a node the builder made keeps its strategy and split plane; its box, primitive
// count, depth and probabilities are those it has now.
class NodeRecorder final : public BuildObserver {
public:
    void on_node(const NodeInfo& info) override {
        if (info.index >= built_.size()) built_.resize(info.index + 1);
        built_[info.index] = info;
    }

    void replay(const Bvh& bvh, std::span<const std::uint32_t> origin,
                const std::function<double(const Aabb&)>& probability, const CostConstants& costs,
                BuildObserver& observer) const {
        // Primitives below each node: children follow their parents in the layout.
        std::vector<std::uint32_t> below(bvh.nodes.size(), 0);
        for (std::size_t i = bvh.nodes.size(); i-- > 0;) {
            const Node& n = bvh.nodes[i];
            if (i != 1) below[i] = n.is_leaf() ? n.count : below[n.first] + below[n.first + 1];
        }
        bvh.for_each_node([&](std::uint32_t index, int depth) {
            const Node& n = bvh.nodes[index];
            NodeInfo info;
            if (origin[index] != kReinsertedNode) {
                info = built_[origin[index]];
            } else {
                info.strategy = SplitStrategy::reinsertion;
            }
            info.index = index;
            info.depth = depth;
            info.bounds = n.bounds();
            info.count = below[index];
            info.leaf = n.is_leaf();
            info.p_father = probability(info.bounds);
            if (!info.leaf) {
                info.p_left = probability(bvh.nodes[n.first].bounds());
                info.p_right = probability(bvh.nodes[n.first + 1].bounds());
                info.split_cost =
                    costs.leaf(below[n.first], info.p_left) + costs.leaf(below[n.first + 1], info.p_right);
            }
            observer.on_node(info);
        });
    }

private:
    std::vector<NodeInfo> built_;  // by the index in the tree as built
};

}  // namespace

std::array<int, 3> split_orientations(Orientation orientation, const Aabb& box, const InfluenceArea* area,
                                      std::array<double, 3>& quality) {
    const Vec3 e = box.extent();
    if (orientation != Orientation::facing) {
        const double longest = std::max({e.x, e.y, e.z});
        for (int k = 0; k < 3; ++k) quality[std::size_t(k)] = longest > 0 ? e[k] / longest : 1.0;
    } else {
        const Vec3 v = area->direction_at(box.center());
        const double sum = std::fabs(v.x) + std::fabs(v.y) + std::fabs(v.z);
        for (int k = 0; k < 3; ++k) {
            const double s = std::fabs(v[k]) / sum;
            quality[std::size_t(k)] = (1 - s) * (1 - s);
        }
    }
    std::array<int, 3> order = {0, 1, 2};
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return quality[std::size_t(a)] > quality[std::size_t(b)]; });
    return order;
}

std::function<double(const Aabb&)> build_probability(const BuildParams& params, const InfluenceArea* area,
                                                     const Aabb& root, const BoxProbabilityFunction* custom) {
    const SahProbability sah{1.0 / std::max(double(Box4(root).half_area()), 1e-300)};
    if (params.heuristic == Heuristic::pah)
        return [pah = AreaProbability{area, params.sah_weight, sah, params.paper_probability}](const Aabb& b) {
            return pah(Box4(b));
        };
    if (params.heuristic == Heuristic::custom)
        return [f = FunctionProbability{custom}](const Aabb& b) { return f(Box4(b)); };
    return [sah](const Aabb& b) { return sah(Box4(b)); };
}

void BuildParams::validate() const {
    auto fail = [](const std::string& field, const std::string& why) {
        throw ParameterError("build parameter '" + field + "' " + why);
    };
    auto positive_int = [&](const char* field, int v, int lo, int hi) {
        if (v < lo || v > hi)
            fail(field, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(v));
    };
    auto non_negative = [&](const char* field, float v) {
        if (!(v >= 0) || std::isinf(v)) fail(field, "must be finite and >= 0, got " + std::to_string(v));
    };
    positive_int("bins", bins, 2, kMaxBins);
    positive_int("max_triangles_per_leaf", max_triangles_per_leaf, 1, 1 << 30);
    positive_int("max_leaf_size", max_leaf_size, max_triangles_per_leaf, 1 << 30);
    positive_int("max_levels", max_levels, 1, kTraversalStackSize - 8);
    positive_int("max_non_fallback_levels", max_non_fallback_levels, 0, 1 << 30);
    positive_int("optimize", optimize, 0, 1 << 20);
    non_negative("spatial_alpha", spatial_alpha);
    if (!(reference_budget >= 0 && reference_budget <= 16))
        fail("reference_budget", "must be in [0, 16], got " + std::to_string(reference_budget));
    non_negative("max_leaf_cost", max_leaf_cost);
    non_negative("max_leaf_area", max_leaf_area);
    non_negative("max_leaf_hit_probability", max_leaf_hit_probability);
    non_negative("split_plane_quality_threshold", split_plane_quality_threshold);
    non_negative("acceptable_children_father_hit_probability_ratio", acceptable_children_father_hit_probability_ratio);
    non_negative("excellent_children_father_hit_probability_ratio", excellent_children_father_hit_probability_ratio);
    non_negative("c_box", costs.c_box);
    if (!(sah_weight >= 0 && sah_weight <= 1)) fail("sah_weight", "must be in [0, 1], got " + std::to_string(sah_weight));
    if (!(costs.c_tri > 0) || std::isinf(costs.c_tri)) fail("c_tri", "must be finite and > 0");
    if (width != 2 && width != 4 && width != 8) fail("width", "must be 2, 4 or 8, got " + std::to_string(width));
    collapse.validate();
}

BuildParams BuildParams::preset(Quality quality) {
    BuildParams params;
    switch (quality) {
        case Quality::fast:
            params.bins = 8;
            params.max_triangles_per_leaf = 8;
            break;
        case Quality::medium: break;
        case Quality::high:
            params.spatial_splits = true;
            params.optimize = 3;
            break;
    }
    return params;
}

Bvh build(std::span<const Aabb> boxes, const BuildParams& params, const InfluenceArea* area, int threads,
          BuildObserver* observer, const BoxProbabilityFunction* custom, const ReferenceSplitter* splitter) {
    params.validate();
    if (params.spatial_splits && (splitter == nullptr || !*splitter))
        throw ParameterError("build: spatial splits need a reference splitter (TriangleBvh gives one)");
    if ((params.heuristic == Heuristic::pah || params.orientation == Orientation::facing) && !area)
        throw ParameterError("build: PAH and SPFH (orientation 'facing') need an influence area");
    if (params.heuristic == Heuristic::custom && (custom == nullptr || !*custom))
        throw ParameterError("build: heuristic 'custom' needs a probability function");
    if (boxes.size() >= (std::size_t(1) << 31) ||
        (params.spatial_splits && double(boxes.size()) * (1.0 + params.reference_budget) >= double(1u << 31)))
        throw MeshError("build: too many primitives");
    if (params.paper_splits) {  // the original's builder, splitting at the boxes' centres
        std::vector<Vec3> centres(boxes.size());
        for (std::size_t i = 0; i < boxes.size(); ++i) centres[i] = boxes[i].center();
        return paper_build(boxes, centres, params, area, observer);
    }
    Bvh bvh;
    if (boxes.empty()) {
        if (observer) observer->on_finish(bvh);
        return bvh;
    }
    detail::run_with_threads(threads, [&] {
        using Bounds = std::pair<Box4, Box4>;  // of the boxes, of the centres (exact merge)
        const auto [box, centroids] = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, boxes.size(), kBinningGrain), Bounds{},
            [&](const auto& r, Bounds acc) {
                for (std::size_t i = r.begin(); i < r.end(); ++i) {
                    const Box4 b(boxes[i]);
                    acc.first.extend(b);
                    acc.second.extend(b.lo + b.hi);
                }
                return acc;
            },
            [](Bounds a, const Bounds& b) {
                a.first.extend(b.first);
                a.second.extend(b.second);
                return a;
            });
        const bool record = observer != nullptr;
        // With the optimisation, the observer hears of the optimised tree's nodes.
        NodeRecorder recorder;
        BuildObserver* heard = params.optimize > 0 && observer ? &recorder : observer;
        const SahProbability sah{1.0 / std::max(double(box.half_area()), 1e-300)};
        // A heuristic is a probability type and one line here.
        switch (params.heuristic) {
            case Heuristic::pah:
                bvh = Builder(boxes, params, area, AreaProbability{area, params.sah_weight, sah, params.paper_probability},
                              record, splitter)
                          .run(box, centroids, heard);
                break;
            case Heuristic::custom:
                bvh = Builder(boxes, params, area, FunctionProbability{custom}, record, splitter)
                          .run(box, centroids, heard);
                break;
            case Heuristic::sah:
                bvh = Builder(boxes, params, area, sah, record, splitter).run(box, centroids, heard);
                break;
        }
        if (params.optimize == 0) return;
        const auto probability = build_probability(params, area, aabb(box), custom);
        const ReinsertionResult result = reinsert(bvh, probability, params.costs, params.optimize, params.max_levels);
        if (!observer) return;
        recorder.replay(bvh, result.origin, probability, params.costs, *observer);
        observer->on_finish(bvh);
    });
    return bvh;
}

}  // namespace bvhlab
