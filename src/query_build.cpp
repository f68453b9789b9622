#include "bvhlab/query_build.h"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

#include "bvhlab/errors.h"
#include "bvhlab/intersect.h"

namespace bvhlab {

namespace {

// The any-hit traversal cost of one ray through a binary tree, children in stored order, as
// TriangleBvh::intersect<Mode::any> counts it (TraversalStats::cost).
double any_hit_cost(const Bvh& bvh, std::span<const Triangle> triangles, const Ray& ray, const CostConstants& costs,
                    std::vector<std::uint32_t>& stack) {
    const BoxRay box_ray(ray);
    const TriangleRay tri_ray(ray);
    double cost = costs.c_box;  // the root's own box test
    if (box_ray.enter(bvh.nodes[0].box(), ray.tmin, ray.tmax) == kInf) return cost;
    stack.assign(1, 0);
    while (!stack.empty()) {
        const Node& node = bvh.nodes[stack.back()];
        stack.pop_back();
        if (node.is_leaf()) {
            for (std::uint32_t i = 0; i < node.count; ++i) {
                cost += costs.c_tri;
                float t, u, v;
                if (tri_ray.intersect(triangles[node.first + i], ray.tmin, ray.tmax, t, u, v)) return cost;
            }
            continue;
        }
        cost += 2.0 * costs.c_box;
        for (std::uint32_t c = node.first + 1;; --c) {  // the first child on top
            if (box_ray.enter(bvh.nodes[c].box(), ray.tmin, ray.tmax) != kInf) stack.push_back(c);
            if (c == node.first) break;
        }
    }
    return cost;
}

// The rays' weighted cost, traced in parallel and added in ray order (the same sum for any
// thread count).
double any_hit_cost(const Bvh& bvh, std::span<const Triangle> triangles, std::span<const Ray> rays,
                    std::span<const double> weights, const CostConstants& costs) {
    std::vector<double> each(rays.size());
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 256), [&](const auto& range) {
        std::vector<std::uint32_t> stack;
        for (std::size_t r = range.begin(); r < range.end(); ++r)
            each[r] = weights[r] * any_hit_cost(bvh, triangles, rays[r], costs, stack);
    });
    double cost = 0;
    for (const double c : each) cost += c;
    return cost;
}

}  // namespace

std::vector<std::uint32_t> order_for_any_hits(Bvh& bvh, std::span<const Triangle> triangles, std::span<const Ray> rays,
                                              std::span<const double> weights, const CostConstants& costs) {
    if (bvh.empty() || bvh.nodes[0].is_leaf()) return {};
    const std::size_t n = bvh.nodes.size();
    std::vector<std::uint32_t> parent(n, 0);
    for (std::uint32_t i = 0; i < n; ++i)
        if (i != 1 && !bvh.nodes[i].is_leaf()) parent[bvh.nodes[i].first] = parent[bvh.nodes[i].first + 1] = i;
    // Each ray's pass, in parallel, in blocks of rays: the nodes it meets, in the order met,
    // each with its leaf's triangles tested up to the first hit (a leaf) or whether the ray
    // meets the second child with no hit below the first, and the other way round (an
    // interior node: bits 0 and 1).
    struct Met {
        std::uint32_t node, value;
    };
    constexpr std::size_t kBlock = 1024;
    const std::size_t blocks = (rays.size() + kBlock - 1) / kBlock;
    std::vector<std::vector<Met>> found(blocks);
    std::vector<std::vector<std::uint32_t>> ends(blocks);  // where each ray's entries end
    tbb::enumerable_thread_specific<std::pair<std::vector<std::int64_t>, std::vector<std::int64_t>>> stamps(
        [n] { return std::make_pair(std::vector<std::int64_t>(n, -1), std::vector<std::int64_t>(n, -1)); });
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const auto& range) {
        auto& [met_stamp, hit_stamp] = stamps.local();
        std::vector<std::uint32_t> stack;
        for (std::size_t k = range.begin(); k < range.end(); ++k) {
            std::vector<Met>& out = found[k];
            for (std::size_t r = k * kBlock; r < std::min(rays.size(), (k + 1) * kBlock); ++r) {
                const Ray& ray = rays[r];
                const BoxRay box_ray(ray);
                const TriangleRay tri_ray(ray);
                const auto id = std::int64_t(r);
                const std::size_t first = out.size();
                stack.clear();
                if (box_ray.enter(bvh.nodes[0].box(), ray.tmin, ray.tmax) != kInf) stack.push_back(0);
                while (!stack.empty()) {
                    const std::uint32_t m = stack.back();
                    stack.pop_back();
                    met_stamp[m] = id;
                    const Node& node = bvh.nodes[m];
                    if (!node.is_leaf()) {
                        out.push_back({m, 0});
                        for (const std::uint32_t c : {node.first, node.first + 1})
                            if (box_ray.enter(bvh.nodes[c].box(), ray.tmin, ray.tmax) != kInf) stack.push_back(c);
                        continue;
                    }
                    std::uint32_t count = 0;
                    bool hit = false;
                    while (count < node.count && !hit) {
                        float t, u, v;
                        hit = tri_ray.intersect(triangles[node.first + count++], ray.tmin, ray.tmax, t, u, v);
                    }
                    out.push_back({m, count});
                    for (std::uint32_t x = m; hit && hit_stamp[x] != id; x = parent[x]) {
                        hit_stamp[x] = id;
                        if (x == 0) break;
                    }
                }
                for (std::size_t e = first; e < out.size(); ++e) {
                    const Node& node = bvh.nodes[out[e].node];
                    if (node.is_leaf()) continue;
                    const std::uint32_t a = node.first, b = node.first + 1;
                    out[e].value = std::uint32_t(met_stamp[b] == id && hit_stamp[a] != id) |
                                   std::uint32_t(met_stamp[a] == id && hit_stamp[b] != id) << 1;
                }
                ends[k].push_back(std::uint32_t(out.size()));
            }
        }
    });
    // Per node, weighted over the rays, added in ray order (the same sums for any thread
    // count): meeting it; its any-hit leaf cost (leaves); and, of an interior node's met rays,
    // those that go on to its second child, or to its first were it second.
    std::vector<double> meet(n, 0), leaf(n, 0), second_after_first(n, 0), first_after_second(n, 0);
    for (std::size_t k = 0; k < blocks; ++k) {
        std::size_t e = 0;
        for (std::size_t i = 0; i < ends[k].size(); ++i) {
            const double w = weights[k * kBlock + i];
            for (; e < ends[k][i]; ++e) {
                const Met& m = found[k][e];
                meet[m.node] += w;
                if (bvh.nodes[m.node].is_leaf()) {
                    leaf[m.node] += w * costs.c_tri * m.value;
                    continue;
                }
                if (m.value & 1) second_after_first[m.node] += w;
                if (m.value & 2) first_after_second[m.node] += w;
            }
        }
    }
    // Bottom up (children after their parents in `order`, read backwards): K(n), the weighted
    // any-hit cost below n of the rays that meet it, each node's children in the cheaper order.
    std::vector<std::uint32_t> order{0};
    for (std::size_t i = 0; i < order.size(); ++i)
        if (!bvh.nodes[order[i]].is_leaf()) order.insert(order.end(), {bvh.nodes[order[i]].first, bvh.nodes[order[i]].first + 1});
    std::vector<double> below(n, 0);
    std::vector<std::uint32_t> swapped;
    for (auto it = order.rbegin(); it != order.rend(); ++it) {
        const Node& node = bvh.nodes[*it];
        if (node.is_leaf()) {
            below[*it] = leaf[*it];
            continue;
        }
        const std::uint32_t a = node.first, b = node.first + 1;
        const auto mean = [&](std::uint32_t c) { return meet[c] > 0 ? below[c] / meet[c] : 0.0; };
        const double as_stored = below[a] + second_after_first[*it] * mean(b);
        const double reversed = below[b] + first_after_second[*it] * mean(a);
        below[*it] = 2.0 * costs.c_box * meet[*it] + std::min(as_stored, reversed);
        if (reversed < as_stored) swapped.push_back(a);
    }
    if (swapped.empty()) return {};
    const double before = any_hit_cost(bvh, triangles, rays, weights, costs);
    for (const std::uint32_t a : swapped) std::swap(bvh.nodes[a], bvh.nodes[a + 1]);
    if (any_hit_cost(bvh, triangles, rays, weights, costs) < before) return swapped;
    for (const std::uint32_t a : swapped) std::swap(bvh.nodes[a], bvh.nodes[a + 1]);
    return {};
}

namespace {

// What a candidate's build reported, told again to the caller's observer if it is kept.
struct Recorder final : BuildObserver {
    std::vector<NodeInfo> nodes;
    void on_node(const NodeInfo& n) override { nodes.push_back(n); }
};

}  // namespace

QueryTree build_for_query(const Mesh& mesh, const BuildParams& params, Mode query, const InfluenceArea& area,
                          const Visibility& visibility, int threads, BuildObserver* observer,
                          std::optional<std::span<const std::uint32_t>> subset) {
    if (params.heuristic != Heuristic::pah)
        throw ParameterError(std::string("a tree built for a query takes the area's P and P_reach: it needs heuristic "
                                         "'pah', got '") + kHeuristicNames[std::size_t(params.heuristic)] + "'");
    if (query == Mode::all)
        throw ParameterError("a tree built for a query is for closest or any hits: all hits take the area's P");
    const BoxProbabilityFunction reach = visibility.reach_function();
    // For any hits, the binary tree's children in the order that ends the visibility's rays
    // soonest (a wide tree keeps it: its nodes take the binary subtrees left to right).
    const bool order = query == Mode::any;
    const std::vector<Ray> cells = order ? visibility.rays() : std::vector<Ray>{};
    std::vector<std::uint32_t> swapped;
    const TreeRefiner refine = [&](Bvh& tree, std::span<const Triangle> triangles) {
        swapped = order_for_any_hits(tree, triangles, cells, visibility.weight(), params.costs);
    };
    QueryTree best;
    Recorder best_record;
    for (const QueryCandidate candidate : {QueryCandidate::reach, QueryCandidate::pah, QueryCandidate::sah}) {
        BuildParams p = params;
        p.heuristic = candidate == QueryCandidate::reach ? Heuristic::custom
                      : candidate == QueryCandidate::pah ? Heuristic::pah
                                                         : Heuristic::sah;
        Recorder record;
        swapped.clear();
        auto tree = std::make_unique<TriangleBvh>(mesh, p, threads, &area, observer ? &record : nullptr, subset,
                                                  candidate == QueryCandidate::reach ? &reach : nullptr,
                                                  order ? &refine : nullptr);
        // The records name nodes by index: a swapped pair's records change places too.
        if (!swapped.empty()) {
            std::vector<std::uint32_t> moved(tree->bvh().nodes.size());
            for (std::uint32_t i = 0; i < moved.size(); ++i) moved[i] = i;
            for (const std::uint32_t a : swapped) std::swap(moved[a], moved[a + 1]);
            for (NodeInfo& info : record.nodes) info.index = moved[info.index];
        }
        const double cost = visibility.traced_cost(*tree, query, params.costs, threads);
        best.choice.predicted[std::size_t(candidate)] = cost;
        if (!best.tree || cost < best.choice.predicted[std::size_t(best.choice.kept)]) {
            best.tree = std::move(tree);
            best.choice.kept = candidate;
            best_record = std::move(record);
        }
    }
    if (observer) {
        for (const NodeInfo& n : best_record.nodes) observer->on_node(n);
        observer->on_finish(best.tree->bvh());
    }
    return best;
}

}  // namespace bvhlab
