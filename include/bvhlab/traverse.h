// One traversal kernel for every query. What happens in a leaf is a callback, so the same
// loop serves closest-hit, any-hit and all-hits queries over any primitive.
#pragma once

#include <cstdint>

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

// Deeper than any tree `build` makes (BuildParams::max_levels is at most this less 8).
inline constexpr int kTraversalStackSize = 128;

// Walks the nodes whose boxes the segment [ray.tmin, tmax] meets. `leaf(first, count, tmax)`
// handles a leaf (primitive slots [first, first + count)); it may lower tmax (closest mode)
// and returns true to stop the traversal (any mode).
// An interior node that is entered costs the box tests of its two children.
// What a traversal may ask for when it meets a leaf it will visit later: by default nothing.
// (The binary loop takes one for symmetry with the wide loop, and asks for nothing.)
struct NoPrefetch {
    void operator()(std::uint32_t, std::uint32_t) const {}
};

template <Mode mode, class Stats, class Leaf, class LeafPrefetch = NoPrefetch>
void traverse(const Bvh& bvh, const Ray& ray, Stats& stats, Leaf&& leaf, const LeafPrefetch& = {}) {
    if (bvh.nodes.empty()) return;
    const Node* nodes = bvh.nodes.data();
    const BoxRay box_ray(ray);
    float tmax = ray.tmax;
    stats.box(1);
    if (box_ray.enter(nodes[0].box(), ray.tmin, tmax) == kInf) return;

    struct Entry {
        std::uint32_t node;
        float t;
    };
    Entry stack[kTraversalStackSize];
    int size = 0;
    std::uint32_t index = 0;
    while (true) {
        const Node& node = nodes[index];
        if (node.is_leaf()) {
            stats.leaf();
            if (leaf(node.first, node.count, tmax)) return;
        } else {
            stats.interior();
            stats.box(2);
            const std::uint32_t left = node.first, right = node.first + 1;
            const float t_left = box_ray.enter(nodes[left].box(), ray.tmin, tmax);
            const float t_right = box_ray.enter(nodes[right].box(), ray.tmin, tmax);
            if (t_left != kInf) {
                if (t_right != kInf) {
                    const bool swap = mode == Mode::closest && t_right < t_left;
                    stack[size++] = swap ? Entry{left, t_left} : Entry{right, t_right};
                    index = swap ? right : left;
                } else {
                    index = left;
                }
                continue;
            }
            if (t_right != kInf) {
                index = right;
                continue;
            }
        }
        // Pop the next subtree that can still hold a nearer hit.
        do {
            if (size == 0) return;
            --size;
        } while (mode == Mode::closest && stack[size].t > tmax);
        index = stack[size].node;
    }
}

}  // namespace bvhlab
