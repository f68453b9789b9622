// Optimising a built tree by reinsertion: subtrees are taken out and put back where the cost
// model says the tree costs least, under whatever P built it (SAH, PAH, a custom P). This is
// the insertion-based optimisation of Bittner, Hapala and Havran (2013) in its subtree-moving
// form (as in Meister and Bittner's parallel reinsertion): each move is exact (the whole tree's
// predicted cost changes by exactly the gain it was chosen for), no move raises the cost, and
// the result does not depend on the thread count (the moves are made one after another).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "bvhlab/bvh.h"

namespace bvhlab {

// Nodes of the optimised tree made by a move rather than by the builder: the new parent of a
// moved subtree (ReinsertionResult::origin).
inline constexpr std::uint32_t kReinsertedNode = 0xffffffffu;

struct ReinsertionResult {
    int rounds = 0;          // rounds run (fewer than asked when one moved nothing)
    std::size_t moves = 0;   // subtrees moved
    double cost_before = 0;  // Bvh::predicted_cost under the probability, before and after
    double cost_after = 0;
    // For each node of the optimised tree (by index; 1 is padding): the index it had in the
    // tree as built, or kReinsertedNode for a moved subtree's new parent.
    std::vector<std::uint32_t> origin;
};

// Runs up to `rounds` rounds on `bvh` (laid out again afterwards, depth first as the builder
// lays trees out, with the leaves' primitives in the new leaf order). Each round takes the
// interior nodes with the largest P (the ones whose placement matters most; a share of the
// tree, at least one), and moves each to the place that lowers the predicted cost most, found by a
// branch-and-bound search from the root, if it lowers it at all. No leaf ends deeper than
// `max_levels`. Probabilities must be safe to call from one thread (they are called from it).
ReinsertionResult reinsert(Bvh& bvh, const std::function<double(const Aabb&)>& probability,
                           const CostConstants& costs, int rounds, int max_levels);

}  // namespace bvhlab
