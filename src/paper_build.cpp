// The original program's builder (paper.h): its candidate planes, its children's costs, its
// orientation loop and fallback, reproduced rule for rule. Planes are binned, not swept one
// by one: each centre is placed between the planes it lies between (compared with the planes'
// own float positions), so every plane gets exactly the triangles the original gave it.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include "bvhlab/paper.h"

namespace bvhlab {
namespace {

constexpr double kUnbounded = std::numeric_limits<double>::max();

struct Split {
    int axis = -1, plane = -1;  // plane i lies at lo + (hi - lo) / bins * i
    float position = 0;
    double cost = kUnbounded, p_left = kUnbounded, p_right = kUnbounded;
    Aabb left, right;
    [[nodiscard]] bool valid() const { return axis >= 0; }
};

struct TmpNode {
    Aabb box;
    std::uint32_t begin = 0, end = 0;
    std::int32_t left = -1;  // children at left and left + 1
    int depth = 0;
    NodeInfo info;
};

class PaperBuilder {
public:
    PaperBuilder(std::span<const Aabb> boxes, std::span<const Vec3> centres, const BuildParams& params,
                 const InfluenceArea* area, const Aabb& root)
        : boxes_(boxes), centres_(centres), params_(params), area_(area),
          inv_root_area_(1.0 / std::max(double(root.half_area()), 1e-300)), ids_(boxes.size()) {
        for (std::uint32_t i = 0; i < ids_.size(); ++i) ids_[i] = i;
        nodes_.push_back({root, 0, std::uint32_t(boxes.size()), -1, 0, {}});
        split(0, params.paper_root_orientation ? kUnbounded : probability(root, false));
    }

    Bvh flatten(BuildObserver* observer) const {
        Bvh bvh;
        bvh.nodes.resize(2);
        bvh.prim_ids.reserve(ids_.size());
        struct Item {
            std::uint32_t tmp, out;
        };
        std::vector<Item> stack{{0, 0}};
        while (!stack.empty()) {
            const Item item = stack.back();
            stack.pop_back();
            const TmpNode& t = nodes_[item.tmp];
            bvh.nodes[item.out].lo = t.box.lo;
            bvh.nodes[item.out].hi = t.box.hi;
            if (observer) {
                NodeInfo info = t.info;
                info.index = item.out;
                observer->on_node(info);
            }
            if (t.left < 0) {
                bvh.nodes[item.out].first = std::uint32_t(bvh.prim_ids.size());
                bvh.nodes[item.out].count = t.end - t.begin;
                for (std::uint32_t i = t.begin; i < t.end; ++i) bvh.prim_ids.push_back(ids_[i]);
                continue;
            }
            const auto pair = std::uint32_t(bvh.nodes.size());
            bvh.nodes[item.out].first = pair;
            bvh.nodes[item.out].count = 0;
            bvh.nodes.resize(bvh.nodes.size() + 2);
            stack.push_back({std::uint32_t(t.left + 1), pair + 1});
            stack.push_back({std::uint32_t(t.left), pair});
        }
        if (observer) observer->on_finish(bvh);
        return bvh;
    }

private:
    // P under the build's heuristic, or SAH's (the fallback). The original clamped each to 1,
    // which none exceeds here: a node lies inside the root, and an area's P is a share.
    [[nodiscard]] double probability(const Aabb& box, bool sah) const {
        if (sah || params_.heuristic == Heuristic::sah) return double(box.half_area()) * inv_root_area_;
        return params_.paper_probability ? paper_probability(*area_, box) : area_->probability(box);
    }

    // Where the planes of a node lie on an axis: over its box (the original's), or over the
    // bounds of its centres (paper_planes off).
    struct Planes {
        float lo, hi;
        int last;  // planes 1 .. last
    };
    [[nodiscard]] Planes planes(const TmpNode& node, int axis) const {
        if (params_.paper_planes) return {node.box.lo[axis], node.box.hi[axis], params_.bins - 2};
        float lo = kInf, hi = -kInf;
        for (std::uint32_t i = node.begin; i < node.end; ++i) {
            lo = std::min(lo, centres_[ids_[i]][axis]);
            hi = std::max(hi, centres_[ids_[i]][axis]);
        }
        return {lo, hi, params_.bins - 1};
    }
    [[nodiscard]] float plane(const Planes& p, int i) const {
        return p.lo + (p.hi - p.lo) / float(params_.bins) * float(i);
    }

    // The best of the node's planes on one axis (the first of equal costs), under the
    // heuristic or SAH.
    [[nodiscard]] Split sweep(const TmpNode& node, int axis, bool sah) const {
        const int nb = params_.bins;
        const Planes at = planes(node, axis);
        const int last = at.last;  // bin b holds the centres between planes b and b + 1
        std::vector<Aabb> bin_box(std::size_t(last) + 1);
        std::vector<std::uint32_t> bin_count(std::size_t(last) + 1, 0);
        const float lo = at.lo, extent = at.hi - at.lo;
        for (std::uint32_t i = node.begin; i < node.end; ++i) {
            const float c = centres_[ids_[i]][axis];
            int b = extent > 0 ? int(std::floor((c - lo) / extent * float(nb))) : 0;
            b = std::clamp(b, 0, last);
            while (b > 0 && c < plane(at, b)) --b;
            while (b < last && c >= plane(at, b + 1)) ++b;
            bin_box[std::size_t(b)].extend(boxes_[ids_[i]]);
            ++bin_count[std::size_t(b)];
        }
        std::vector<Aabb> right_box(std::size_t(last) + 2);
        std::vector<std::uint32_t> right_count(std::size_t(last) + 2, 0);
        for (int b = last; b >= 0; --b) {
            right_box[std::size_t(b)] = right_box[std::size_t(b) + 1];
            right_box[std::size_t(b)].extend(bin_box[std::size_t(b)]);
            right_count[std::size_t(b)] = right_count[std::size_t(b) + 1] + bin_count[std::size_t(b)];
        }
        Split best;
        Aabb left;
        std::uint32_t nl = 0;
        const double c_tri = params_.costs.c_tri;
        for (int i = 1; i <= last; ++i) {
            left.extend(bin_box[std::size_t(i) - 1]);
            nl += bin_count[std::size_t(i) - 1];
            const std::uint32_t nr = right_count[std::size_t(i)];
            if (nl == 0 || nr == 0) continue;
            const double pl = probability(left, sah), pr = probability(right_box[std::size_t(i)], sah);
            const double cost = c_tri * (pl * nl + pr * nr);
            if (cost < best.cost) best = {axis, i, plane(at, i), cost, pl, pr, left, right_box[std::size_t(i)]};
        }
        return best;
    }

    void split(std::uint32_t index, double p_father) {
        const TmpNode node = nodes_[index];
        const std::uint32_t n = node.end - node.begin;
        NodeInfo& info = nodes_[index].info;
        info.depth = node.depth;
        info.bounds = node.box;
        info.count = n;
        info.leaf = true;
        const double p_node = probability(node.box, false);
        info.p_father = p_node;
        if (n <= std::uint32_t(params_.max_triangles_per_leaf) || node.depth >= params_.max_levels) return;
        const CostConstants& costs = params_.costs;
        if ((params_.max_leaf_cost > 0 && costs.leaf(n, p_node) <= params_.max_leaf_cost) ||
            (params_.max_leaf_area > 0 && 2 * node.box.half_area() <= params_.max_leaf_area) ||
            (params_.max_leaf_hit_probability > 0 && p_node <= params_.max_leaf_hit_probability))
            return;

        const bool fallback_only = node.depth >= params_.max_non_fallback_levels;
        Split best;          // the split that will be made
        double best_cost = kUnbounded, best_pl = kUnbounded, best_pr = kUnbounded;  // its costs, as the loop sees them
        SplitStrategy strategy = SplitStrategy::heuristic;
        int tried = 0, last_axis = -1;
        const auto consider = [&](const Split& s) {
            if (s.valid() && s.cost < best_cost) {
                best = s;
                best_cost = s.cost, best_pl = s.p_left, best_pr = s.p_right;
            }
        };
        if (params_.orientation == Orientation::all && !fallback_only) {
            for (int k = 0; k < 3; ++k, ++tried) consider(sweep(node, k, false));
        } else {
            std::array<double, 3> quality, lengths;
            const auto order = split_orientations(fallback_only ? Orientation::longest : params_.orientation,
                                                  node.box, area_, quality);
            const auto by_length = split_orientations(Orientation::longest, node.box, area_, lengths);
            for (const int axis0 : order) {
                int axis = axis0;
                const double ratio = best_pl == kUnbounded ? kUnbounded : (best_pl + best_pr) / p_father;
                if (ratio <= params_.excellent_children_father_hit_probability_ratio) break;
                bool forced = fallback_only;
                if (!fallback_only && quality[std::size_t(axis0)] < params_.split_plane_quality_threshold) {
                    if (ratio <= params_.acceptable_children_father_hit_probability_ratio) break;
                    forced = true;
                    best_cost = best_pl = best_pr = kUnbounded;  // the split itself stays until replaced
                    strategy = SplitStrategy::fallback;
                    if (!params_.paper_fallback_axis) {  // bvhlab's: the longest axis that splits
                        for (const int k : by_length) {
                            ++tried;
                            const Split s = sweep(node, k, true);
                            consider(s);
                            if (s.valid()) break;
                        }
                        break;
                    }
                    axis = by_length[0] == last_axis ? by_length[1] : by_length[0];
                }
                ++tried;
                consider(sweep(node, axis, forced));
                if (forced && !fallback_only) break;
                last_axis = axis;
            }
            if (fallback_only) strategy = SplitStrategy::fallback;
        }
        if (!best.valid()) return;  // no plane leaves triangles on both sides
        if (!params_.always_split && n <= std::uint32_t(params_.max_leaf_size) &&
            costs.leaf(n, p_node) <= costs.interior(2, p_node) + best.cost)
            return;

        // Partition by the chosen plane, as the sweep counted.
        const float position = best.position;
        const auto mid = std::uint32_t(
            std::stable_partition(ids_.begin() + node.begin, ids_.begin() + node.end,
                                  [&](std::uint32_t id) { return centres_[id][best.axis] < position; }) -
            ids_.begin());
        const auto left = std::int32_t(nodes_.size());
        nodes_[index].left = left;
        info.leaf = false;
        info.strategy = strategy;
        info.orientations_tried = tried;
        info.axis = best.axis;
        info.bin = best.plane;
        info.split_cost = best.cost;
        info.p_left = best.p_left;
        info.p_right = best.p_right;
        nodes_.push_back({best.left, node.begin, mid, -1, node.depth + 1, {}});
        nodes_.push_back({best.right, mid, node.end, -1, node.depth + 1, {}});
        split(std::uint32_t(left), best_pl);
        split(std::uint32_t(left + 1), best_pr);
    }

    std::span<const Aabb> boxes_;
    std::span<const Vec3> centres_;
    const BuildParams& params_;
    const InfluenceArea* area_;
    double inv_root_area_;
    std::vector<std::uint32_t> ids_;
    std::vector<TmpNode> nodes_;
};

}  // namespace

Bvh paper_build(std::span<const Aabb> boxes, std::span<const Vec3> centres, const BuildParams& params,
                const InfluenceArea* area, BuildObserver* observer) {
    params.validate();
    if ((params.heuristic == Heuristic::pah || params.orientation == Orientation::facing) && !area)
        throw ParameterError("paper_build: PAH and SPFH (orientation 'facing') need an influence area");
    if (params.heuristic == Heuristic::custom)
        throw ParameterError("paper_build: the original's builder knows SAH and PAH, not 'custom'");
    if (centres.size() != boxes.size())
        throw ParameterError("paper_build: one centre per box (" + std::to_string(boxes.size()) + " boxes, " +
                             std::to_string(centres.size()) + " centres)");
    if (boxes.empty()) {
        if (observer) observer->on_finish(Bvh{});
        return {};
    }
    Aabb root;
    for (const Aabb& b : boxes) root.extend(b);
    return PaperBuilder(boxes, centres, params, area, root).flatten(observer);
}

}  // namespace bvhlab
