// Traversal of wide trees: the node intersector that tests a node's N child boxes in one SIMD
// test (WideBoxRay, intersect.h), for the loop of traverse.h (children met visited nearest first in closest mode, the
// same leaf callback and counters as for binary trees).
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <type_traits>

#include "bvhlab/intersect.h"
#include "bvhlab/lanes.h"
#include "bvhlab/traverse.h"
#include "bvhlab/wide_bvh.h"

namespace bvhlab {

namespace detail {

// What the node intersectors of a wide tree share, whatever their box test: the node met and its
// children's entry distances, a child's entry, and what a leaf met asks for.
template <int N, class LeafPrefetch>
class WideNodeWalk {
public:
    static constexpr int kMaxChildren = N;
    struct Met {
        const WideNode<N>* node;
        typename Lanes<N>::F t;
    };

    [[nodiscard]] static TraversalEntry entry(const Met& met, int i) {
        return {met.node->first[i], met.node->count[i], met.t[i]};
    }
    [[nodiscard]] static float distance(const Met& met, int i) { return met.t[i]; }
    [[nodiscard]] int children(std::uint32_t index) const { return nodes_[index].children(); }

    // Asks for what a leaf met will need before it is visited (the caller's
    // `leaf_prefetch(first, count)`): when a node meets several children, the others' memory
    // latency overlaps the nearest one's traversal. Interior children are not asked for: all
    // of a node's lines, asked for when it is met, measured 1-2% slower on the bunny, Sponza
    // and Suzanne (bench/vs_embree.cpp's rays). Always inlined: GCC 12 split such a
    // function's prefetches into a part of their own, took it for a call without effects and
    // left it out.
    [[gnu::always_inline]] void prefetch(const TraversalEntry& e) const {
        if (e.count != 0) leaf_prefetch_(e.first, e.count);
    }

protected:
    WideNodeWalk(const WideBvh<N>& bvh, const LeafPrefetch& leaf_prefetch)
        : nodes_(bvh.nodes.data()), leaf_prefetch_(leaf_prefetch) {}
    // Node `index`, as met. Its child references lie past the boxes (the node's last cache line
    // for N = 8): they are asked for now, so that their latency overlaps the box test's.
    [[nodiscard, gnu::always_inline]] const WideNode<N>& visit(std::uint32_t index, Met& met) const {
        met.node = nodes_ + index;
        __builtin_prefetch(met.node->first);
        return *met.node;
    }

private:
    const WideNode<N>* nodes_;
    const LeafPrefetch& leaf_prefetch_;
};

// The node intersector of a wide tree: one SIMD test of a node's N child boxes.
template <int N, class LeafPrefetch>
class WideNodes : public WideNodeWalk<N, LeafPrefetch> {
public:
    using Met = typename WideNodeWalk<N, LeafPrefetch>::Met;

    WideNodes(const WideBvh<N>& bvh, const Ray& ray, const LeafPrefetch& leaf_prefetch)
        : WideNodeWalk<N, LeafPrefetch>(bvh, leaf_prefetch), ray_(ray) {}

    struct Segment {
        typename Lanes<N>::F tmin, far;
    };
    [[nodiscard]] static Segment segment(float tmin, float far) {
        return {splat<N>(tmin), splat<N>(WideBoxRay<N>::finite_far(far))};
    }
    [[nodiscard]] unsigned meet(std::uint32_t index, const Segment& s, Met& met) const {
        const WideNode<N>& node = this->visit(index, met);
        return ray_.meet(&node.bounds[0][0], s.tmin, s.far, met.t);
    }

private:
    WideBoxRay<N> ray_;
};

}  // namespace detail

// Walks the children whose boxes the segment meets, as traverse(Bvh) does: `leaf(first,
// count, tmax)` handles a leaf, may lower tmax (closest mode) and returns true to stop;
// `leaf_prefetch(first, count)` may ask for a leaf's primitives when the leaf is met. The
// root's own box is tested first.
template <Mode mode, int N, class Stats, class Leaf, class LeafPrefetch = NoPrefetch>
void traverse(const WideBvh<N>& bvh, const Ray& ray, Stats& stats, Leaf&& leaf,
              const LeafPrefetch& leaf_prefetch = {}) {
    if (bvh.nodes.empty()) return;
    stats.box(1);
    // The root's children lie inside its box, and the box test is monotone in the box, so a
    // segment that misses the root meets none of them: without counters the test only saves the
    // first node's, and is left out. With counters it is made, as the cost model counts it.
    if constexpr (!std::is_same_v<Stats, NoStats>)
        if (BoxRay(ray).enter(bvh.root.box(), ray.tmin, ray.tmax) == kInf) return;
    const detail::WideNodes<N, LeafPrefetch> nodes(bvh, ray, leaf_prefetch);
    detail::walk<mode>(nodes, TraversalEntry{0, 0, 0.0f}, ray.tmin, ray.tmax, stats, leaf);
}

}  // namespace bvhlab
