// Trees built for the closest or the any hits of an influence area's rays: the candidate trees
// built on P_reach, on the area's P and on SA, the one the area's visibility predicts cheapest
// for the query kept (docs/visibility.md, "Builds for closest and any hits").
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>

#include "bvhlab/area.h"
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

// Builds `params` (heuristic pah) over the mesh's triangles, or those of `subset`, three ways,
// every other parameter the same: on `visibility`'s P_reach, on the area's P and on SA; traces
// the visibility's cell rays through each (Visibility::traced_cost under `query`, closest or
// any) and keeps the cheapest. No one P wins everywhere: P_reach leaves out what a traversal
// pays past the first hit before it finds it, and an any-hit traversal of rays that hit nothing
// (a shadow ray that reaches its light) pays the all-hits cost. `observer` sees the kept tree's
// build. Throws ParameterError for another heuristic or query.
[[nodiscard]] QueryTree build_for_query(const Mesh& mesh, const BuildParams& params, Mode query,
                                        const InfluenceArea& area, const Visibility& visibility, int threads = 0,
                                        BuildObserver* observer = nullptr,
                                        std::optional<std::span<const std::uint32_t>> subset = std::nullopt);

}  // namespace bvhlab
