// Trees built for the closest or the any hits of an influence area's rays: the candidate trees
// built on P_reach, on the area's P and on SA, the one the area's visibility predicts cheapest
// for the query kept (docs/visibility.md, "Builds for closest and any hits").
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "bvhlab/area.h"
#include "bvhlab/bvh.h"
#include "bvhlab/build.h"
#include "bvhlab/mesh.h"
#include "bvhlab/traverse.h"
#include "bvhlab/triangle_bvh.h"
#include "bvhlab/visibility.h"

namespace bvhlab {

// What a candidate tree is built on: P_reach (the sum a closest-hit traversal must pay), the
// area's P (PAH: the all-hits cost), SA (SAH). In this order; the first of equal costs is kept.
enum class QueryCandidate { reach, pah, sah };
inline constexpr std::array<const char*, 3> kQueryCandidateNames = {"reach", "pah", "sah"};

// Which candidate a tree built for a query is, and what each was predicted to cost.
struct QueryChoice {
    QueryCandidate kept = QueryCandidate::reach;
    std::array<double, 3> predicted{};  // each candidate's Visibility::traced_cost, by QueryCandidate
};

struct QueryTree {
    std::unique_ptr<TriangleBvh> tree;
    QueryChoice choice;
};

// Swaps the children of a binary tree's interior nodes where that makes `rays`' any-hit
// traversal cheaper, and returns the nodes whose children it swapped (by their first child's
// index). An any-hit traversal visits a node's children in the order they are stored (walk,
// traverse.h; a wide node's children are binary subtrees left to right) and stops at the first
// hit it finds, so the child that ends more of the rays that
// reach the node for what it costs should go first: the order Ize and Hansen's ray-termination
// SAH asks for, with each ray's termination known instead of estimated. One all-hits pass of
// each ray (weighted by `weights`) finds the nodes it meets, which subtrees hold a hit on its
// segment and what its any-hit test of each leaf costs; bottom up, each node's children are
// put in the order of the lower expected any-hit cost, the cost of a child visited second taken
// as its mean over the rays that meet it. The order is kept only where the rays' traced any-hit
// cost falls; answers never change (any hit is a hit; closest and all hits do not depend on
// the stored order). `triangles` by primitive slot.
std::vector<std::uint32_t> order_for_any_hits(Bvh& bvh, std::span<const Triangle> triangles, std::span<const Ray> rays,
                                              std::span<const double> weights, const CostConstants& costs);

// Builds `params` (heuristic pah) over the mesh's triangles, or those of `subset`, three ways,
// every other parameter the same: on `visibility`'s P_reach, on the area's P and on SA; traces
// the visibility's cell rays through each (Visibility::traced_cost under `query`, closest or
// any) and keeps the cheapest. No one P wins everywhere: P_reach leaves out what a traversal
// pays past the first hit before it finds it, and an any-hit traversal of rays that hit nothing
// (a shadow ray that reaches its light) pays the all-hits cost. `observer` sees the kept tree's
// build. For any hits, each candidate's binary tree has its children ordered for the
// visibility's rays first (order_for_any_hits), before a wide tree is made from it. Throws ParameterError for another
// heuristic or query.
[[nodiscard]] QueryTree build_for_query(const Mesh& mesh, const BuildParams& params, Mode query,
                                        const InfluenceArea& area, const Visibility& visibility, int threads = 0,
                                        BuildObserver* observer = nullptr,
                                        std::optional<std::span<const std::uint32_t>> subset = std::nullopt);

}  // namespace bvhlab
