// Wide BVHs: nodes of N = 4 or 8 children whose boxes are stored per coordinate, so that one
// SIMD test covers all of them. A wide tree is derived from the binary tree the builder made
// (which stays the reference: the cost model and the viewer read it) by a cost-driven
// collapse (docs/wide.md). Its leaves are ranges of the binary tree's primitive order, so both
// share one primitive index array and one triangle array.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <vector>

#include "bvhlab/bvh.h"
#include "bvhlab/errors.h"
#include "bvhlab/geometry.h"

namespace bvhlab {

// A slot that holds no child: its box is empty (+inf .. -inf), so no ray ever meets it.
inline constexpr std::uint32_t kEmptySlot = std::numeric_limits<std::uint32_t>::max();

// Child i: its box is bounds[0][i] .. bounds[5][i] (lo x, hi x, lo y, hi y, lo z, hi z); it is
// an interior node (count[i] == 0: node index first[i]), a leaf (count[i] > 0: primitive slots
// [first[i], first[i] + count[i])) or empty (first[i] == kEmptySlot). Children fill the slots
// from the front. 128 bytes for N = 4, 256 for N = 8.
template <int N>
struct alignas(64) WideNode {
    float bounds[6][N];
    std::uint32_t first[N];
    std::uint32_t count[N];

    [[nodiscard]] int children() const {
        int k = 0;
        while (k < N && first[k] != kEmptySlot) ++k;
        return k;
    }
    [[nodiscard]] Aabb child_bounds(int i) const {
        return {{bounds[0][i], bounds[2][i], bounds[4][i]}, {bounds[1][i], bounds[3][i], bounds[5][i]}};
    }
};
static_assert(sizeof(WideNode<4>) == 128 && sizeof(WideNode<8>) == 256);

// What the collapse weighs: the cost of visiting a wide node (box tests of all its slots at
// once, in units of C_box) against the triangle tests of its leaves, each event weighted by
// its probability, as the builder weighed splits.
struct CollapseParams {
    double node_cost = 8.0;  // a wide node's visit, in units of C_box (measured best for 4 and 8)
    int max_leaf_size = 8;   // leaves the collapse makes hold at most this many primitives

    // Throws ParameterError naming the offending field (as BuildParams knows it:
    // collapse_node_cost, collapse_leaf_size) and value.
    void validate() const;
};

template <int N>
struct WideBvh {
    std::vector<WideNode<N>, AlignedAllocator<WideNode<N>, 64>> nodes;  // nodes[0] is the root
    Node root;  // the root's box, in the binary layout that BoxRay reads (first/count unused)

    [[nodiscard]] bool empty() const { return nodes.empty(); }
    [[nodiscard]] std::size_t node_count() const { return nodes.size(); }
    [[nodiscard]] std::size_t leaf_count() const;
    [[nodiscard]] int depth() const;  // levels of wide nodes below the root
    [[nodiscard]] std::size_t memory_bytes() const { return nodes.size() * sizeof(WideNode<N>); }
    // Visits every node once, parents before children: its index, its box (the slot's box in
    // its parent; the root's own box for the root) and its depth.
    void for_each_node(const std::function<void(std::uint32_t index, const Aabb& box, int depth)>& fn) const;

    // Predicted cost of a traversal that never stops early, the root's own box test counted:
    // C_box P(root) + sum over nodes C_box k(n) P(n) (k: its children) + sum over leaves
    // C_tri |leaf| P(leaf). The same model as Bvh::predicted_cost, for N children a node.
    [[nodiscard]] double predicted_cost(const CostConstants& costs,
                                        const std::function<double(const Aabb&)>& probability) const;
};

// The wide tree of `bvh` that minimises the collapse's cost model under `probability` (the
// one that built `bvh`) and `costs`, found by dynamic programming over the binary tree. An
// empty tree gives an empty tree. `threads` as for `build`.
template <int N>
[[nodiscard]] WideBvh<N> collapse(const Bvh& bvh, const std::function<double(const Aabb&)>& probability,
                                  const CostConstants& costs = {}, const CollapseParams& params = {},
                                  int threads = 0);

extern template struct WideBvh<4>;
extern template struct WideBvh<8>;

}  // namespace bvhlab
