// One traversal loop for every query and every layout. What happens in a leaf is a callback,
// so the loop serves closest-hit, any-hit and all-hits queries over any primitive; how a node's
// children are tested is a node intersector (binary nodes here, wide nodes in
// wide_traverse.h), so the same loop walks every width.
#pragma once

#include <array>
#include <bit>
#include <cstdint>
#include <type_traits>

#include "bvhlab/bvh.h"
#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"
#include "bvhlab/stats.h"

namespace bvhlab {

enum class Mode {
    closest,  // nearest hit: nearer child first, the segment shrinks with every hit
    any,      // some hit: stops at the first
    all,      // every hit: never stops, never shrinks (the cost model's traversal)
};
inline constexpr std::array<const char*, 3> kModeNames = {"closest", "any", "all"};

// Deeper than any tree `build` makes (BuildParams::max_levels is at most this less 8).
inline constexpr int kTraversalStackSize = 128;

// What a traversal may ask for when it meets a leaf it will visit later: by default nothing.
struct NoPrefetch {
    void operator()(std::uint32_t, std::uint32_t) const {}
};

// A subtree to visit: an interior node (count 0: node `first`) or a leaf (count > 0: primitive
// slots [first, first + count)), with the distance at which the segment enters its box.
struct TraversalEntry {
    std::uint32_t first, count;
    float t;
};

namespace detail {

// Sorts stack[base, size) far to near by entry distance `t`, in place (an insertion sort: a
// node's few children), so that the nearest is popped first.
inline void sort_far_to_near(TraversalEntry* stack, int base, int size) {
    for (int a = base + 1; a < size; ++a) {
        const TraversalEntry e = stack[a];
        int j = a;
        for (; j > base && stack[j - 1].t < e.t; --j) stack[j] = stack[j - 1];
        stack[j] = e;
    }
}

// Pops into `current` the next entry that can still hold a nearer hit than the segment's end
// (`cull`: BoxRay::far_distance of tmax, so that ties are kept: see BoxRay::enter), dropping
// those beyond it in closest mode; false when none is left.
template <Mode mode>
[[nodiscard]] inline bool pop_nearer(const TraversalEntry* stack, int& size, float cull, TraversalEntry& current) {
    do {
        if (size == 0) return false;
        --size;
    } while (mode == Mode::closest && stack[size].t > cull);
    current = stack[size];
    return true;
}

// The loop. A node intersector `nodes` has kMaxChildren; segment(tmin, far) gives the segment
// from tmin to the far distance `far` in the form its box tests take (lanes, for a wide node);
// meet(node, segment, met) returns the children of an interior node whose boxes the segment
// meets, as bits, entry(met, i) the i-th of them and distance(met, i) its entry distance;
// children(node) counts a node's children (for the counters); prefetch(e) asks for what a met
// child will need. An interior node that is entered costs the box tests of its children. The
// segment's far end is made again only when a leaf may have shortened it (closest mode).
// Inlined into each traversal, so that the node intersector's ray data stays in registers
// (called, it cost the batch and scene paths 6-8% more instructions).
template <Mode mode, class Nodes, class Stats, class Leaf>
[[gnu::always_inline]] inline void walk(const Nodes& nodes, TraversalEntry current, float tmin, float tmax,
                                        Stats& stats, Leaf& leaf) {
    TraversalEntry stack[kTraversalStackSize * (Nodes::kMaxChildren - 1)];
    int size = 0;
    float cull = BoxRay::far_distance(tmax);
    auto segment = nodes.segment(tmin, cull);
    while (true) {
        if (current.count > 0) {
            stats.leaf();
            if (leaf(current.first, current.count, tmax)) return;
            if constexpr (mode == Mode::closest) {
                cull = BoxRay::far_distance(tmax);
                segment = nodes.segment(tmin, cull);
            }
        } else {
            stats.interior();
            if constexpr (!std::is_same_v<Stats, NoStats>) stats.box(std::uint32_t(nodes.children(current.first)));
            typename Nodes::Met met;
            unsigned hit = nodes.meet(current.first, segment, met);
            if (hit != 0) {
                int i = std::countr_zero(hit);
                hit &= hit - 1;
                if (hit == 0) {  // one child met: no stack
                    current = nodes.entry(met, i);
                    continue;
                }
                const int j = std::countr_zero(hit);
                hit &= hit - 1;
                if (hit == 0) {  // two: the nearer is taken (closest mode), the other pushed
                    // Each entry is made where it goes (made first and then moved, the two
                    // went through memory).
                    const bool swap = mode == Mode::closest && nodes.distance(met, j) < nodes.distance(met, i);
                    stack[size] = nodes.entry(met, swap ? i : j);
                    current = nodes.entry(met, swap ? j : i);
                    nodes.prefetch(stack[size++]);
                    nodes.prefetch(current);
                    continue;
                }
                // More: all are pushed, and the first taken: in closest mode sorted far to near in
                // place, the nearest first; otherwise last to first, so that they are visited in
                // the order they are stored, as two are (what order_for_any_hits arranges).
                if constexpr (mode == Mode::closest) {
                    const int base = size;
                    stack[size++] = nodes.entry(met, i);
                    nodes.prefetch(stack[size - 1]);
                    stack[size++] = nodes.entry(met, j);
                    nodes.prefetch(stack[size - 1]);
                    while (hit != 0) {
                        i = std::countr_zero(hit);
                        hit &= hit - 1;
                        stack[size++] = nodes.entry(met, i);
                        nodes.prefetch(stack[size - 1]);
                    }
                    sort_far_to_near(stack, base, size);
                } else {
                    for (hit |= 1u << i | 1u << j; hit != 0; hit &= ~(1u << i)) {
                        i = 31 - std::countl_zero(hit);
                        stack[size++] = nodes.entry(met, i);
                        nodes.prefetch(stack[size - 1]);
                    }
                }
                current = stack[--size];
                continue;
            }
        }
        if (!pop_nearer<mode>(stack, size, cull, current)) return;
    }
}

// The node intersector of the binary layout: a node's two children side by side.
class BinaryNodes {
public:
    static constexpr int kMaxChildren = 2;
    struct Met {
        std::uint32_t left;
        float t[2];
    };

    struct Segment {
        float tmin, far;
    };

    BinaryNodes(const Bvh& bvh, const BoxRay& ray) : nodes_(bvh.nodes.data()), ray_(ray) {}

    [[nodiscard]] static Segment segment(float tmin, float far) { return {tmin, far}; }
    [[nodiscard]] unsigned meet(std::uint32_t node, const Segment& s, Met& met) const {
        met.left = nodes_[node].first;
        met.t[0] = ray_.enter_within(nodes_[met.left].box(), s.tmin, s.far);
        met.t[1] = ray_.enter_within(nodes_[met.left + 1].box(), s.tmin, s.far);
        return unsigned(met.t[0] != kInf) | unsigned(met.t[1] != kInf) << 1;
    }
    [[nodiscard]] TraversalEntry entry(const Met& met, int i) const { return of(met.left + std::uint32_t(i), met.t[i]); }
    [[nodiscard]] static float distance(const Met& met, int i) { return met.t[i]; }
    [[nodiscard]] TraversalEntry of(std::uint32_t index, float t) const {
        const Node& n = nodes_[index];
        return n.is_leaf() ? TraversalEntry{n.first, n.count, t} : TraversalEntry{index, 0, t};
    }
    [[nodiscard]] static int children(std::uint32_t) { return 2; }
    static void prefetch(const TraversalEntry&) {}

private:
    const Node* nodes_;
    const BoxRay& ray_;
};

}  // namespace detail

// Walks the nodes whose boxes the segment [ray.tmin, tmax] meets. `leaf(first, count, tmax)`
// handles a leaf (primitive slots [first, first + count)); it may lower tmax (closest mode)
// and returns true to stop the traversal (any mode). The root's own box is tested first.
// (`LeafPrefetch` is for symmetry with the wide trees' traverse: binary leaves need none.)
template <Mode mode, class Stats, class Leaf, class LeafPrefetch = NoPrefetch>
void traverse(const Bvh& bvh, const Ray& ray, Stats& stats, Leaf&& leaf, const LeafPrefetch& = {}) {
    if (bvh.nodes.empty()) return;
    const BoxRay box_ray(ray);
    stats.box(1);
    const float t = box_ray.enter(bvh.nodes[0].box(), ray.tmin, ray.tmax);
    if (t == kInf) return;
    const detail::BinaryNodes nodes(bvh, box_ray);
    detail::walk<mode>(nodes, nodes.of(0, t), ray.tmin, ray.tmax, stats, leaf);
}

}  // namespace bvhlab
