// The traversal loop for wide trees: one SIMD test of a node's N child boxes, the children
// met visited nearest first (closest mode), the same leaf callback and counters as the binary
// loop in traverse.h.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>

#include "bvhlab/intersect.h"
#include "bvhlab/lanes.h"
#include "bvhlab/traverse.h"
#include "bvhlab/wide_bvh.h"

namespace bvhlab {

// BoxRay (intersect.h) for N boxes at once, lane for lane the same arithmetic: each lane's
// answer is bit for bit the one BoxRay::enter gives for that box.
template <int N>
struct WideBoxRay {
    using F = typename Lanes<N>::F;
    F org[3], inv_dir[3], inv_dir_far[3];
    int near_row[3];  // row of WideNode::bounds holding the near plane of axis k: 2k or 2k + 1

    explicit WideBoxRay(const BoxRay& ray) {
        for (int k = 0; k < 3; ++k) {
            org[k] = splat<N>(ray.org[k]);
            inv_dir[k] = splat<N>(ray.inv_dir[k]);
            inv_dir_far[k] = splat<N>(ray.inv_dir_far[k]);
            near_row[k] = 2 * k + int(std::signbit(ray.inv_dir[k]));
        }
    }

    // The children whose box the segment [tmin, tmax] meets, as bits, with entry distances.
    [[nodiscard]] unsigned intersect(const WideNode<N>& node, float tmin, float tmax, F& t_enter) const {
        F t0 = splat<N>(tmin), t1 = splat<N>(tmax);
        for (int k = 0; k < 3; ++k) {
            const F tn = (load_lanes<N>(node.bounds[near_row[k]]) - org[k]) * inv_dir[k];
            const F tf = (load_lanes<N>(node.bounds[near_row[k] ^ 1]) - org[k]) * inv_dir_far[k];
            t0 = tn > t0 ? tn : t0;  // a NaN tn keeps t0
            t1 = tf < t1 ? tf : t1;  // a NaN tf keeps t1
        }
        t_enter = t0;
        return mask_bits<N>(t0 <= t1);
    }
};

namespace detail {
// Asks for the cache lines of a child before it is visited: when a node meets several
// children, the others' memory latency overlaps the nearest one's traversal. For a leaf the
// caller's `leaf_prefetch(first, count)` says what to ask for.
template <class Node, class Entry, class LeafPrefetch>
inline void prefetch(const Node* nodes, const Entry& e, const LeafPrefetch& leaf) {
    if (e.count != 0) {
        leaf(e.first, e.count);
        return;
    }
    const char* p = reinterpret_cast<const char*>(nodes + e.first);
    for (std::size_t line = 0; line < sizeof(Node); line += 64) __builtin_prefetch(p + line);
}
}  // namespace detail

// Walks the children whose boxes the segment meets, as traverse(Bvh) does: `leaf(first,
// count, tmax)` handles a leaf, may lower tmax (closest mode) and returns true to stop;
// `leaf_prefetch(first, count)` may ask for a leaf's primitives when the leaf is met. An
// interior node that is entered costs the box tests of its children.
template <Mode mode, int N, class Stats, class Leaf, class LeafPrefetch = NoPrefetch>
void traverse(const WideBvh<N>& bvh, const Ray& ray, Stats& stats, Leaf&& leaf,
              const LeafPrefetch& leaf_prefetch = {}) {
    if (bvh.nodes.empty()) return;
    const BoxRay box_ray(ray);
    float tmax = ray.tmax;
    stats.box(1);
    if (box_ray.enter(bvh.root.box(), ray.tmin, tmax) == kInf) return;
    const WideBoxRay<N> wide_ray(box_ray);
    const WideNode<N>* nodes = bvh.nodes.data();

    struct Entry {
        std::uint32_t first, count;
        float t;
    };
    Entry stack[kTraversalStackSize * (N - 1)];
    int size = 0;
    Entry current{0, 0, 0.0f};
    while (true) {
        if (current.count > 0) {
            stats.leaf();
            if (leaf(current.first, current.count, tmax)) return;
        } else {
            const WideNode<N>& node = nodes[current.first];
            // The child references lie past the boxes (the node's last cache line for N = 8):
            // ask for them now, so that their latency overlaps the box test's.
            __builtin_prefetch(node.first);
            stats.interior();
            if constexpr (!std::is_same_v<Stats, NoStats>) stats.box(std::uint32_t(node.children()));
            typename Lanes<N>::F t;
            unsigned hit = wide_ray.intersect(node, ray.tmin, tmax, t);
            if (hit != 0) {
                int i = std::countr_zero(hit);
                hit &= hit - 1;
                if (hit == 0) {  // one child met: no stack
                    current = {node.first[i], node.count[i], t[i]};
                    continue;
                }
                const Entry first{node.first[i], node.count[i], t[i]};
                detail::prefetch(nodes, first, leaf_prefetch);
                i = std::countr_zero(hit);
                hit &= hit - 1;
                const Entry second{node.first[i], node.count[i], t[i]};
                detail::prefetch(nodes, second, leaf_prefetch);
                if (hit == 0) {  // two: the nearer is taken (closest mode), the other pushed
                    const bool swap = mode == Mode::closest && second.t < first.t;
                    stack[size++] = swap ? first : second;
                    current = swap ? second : first;
                    continue;
                }
                // More: all are pushed, sorted far to near in place (closest mode), and the
                // nearest is taken.
                const int base = size;
                stack[size++] = first;
                stack[size++] = second;
                while (hit != 0) {
                    i = std::countr_zero(hit);
                    hit &= hit - 1;
                    stack[size++] = {node.first[i], node.count[i], t[i]};
                    detail::prefetch(nodes, stack[size - 1], leaf_prefetch);
                }
                if constexpr (mode == Mode::closest) {
                    for (int a = base + 1; a < size; ++a) {
                        const Entry e = stack[a];
                        int j = a;
                        for (; j > base && stack[j - 1].t < e.t; --j) stack[j] = stack[j - 1];
                        stack[j] = e;
                    }
                }
                current = stack[--size];
                continue;
            }
        }
        // Pop the next subtree that can still hold a nearer hit.
        do {
            if (size == 0) return;
            --size;
        } while (mode == Mode::closest && stack[size].t > tmax);
        current = stack[size];
    }
}

}  // namespace bvhlab
