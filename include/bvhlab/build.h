// Top-down binned SAH construction over primitive boxes. The builder knows boxes, not
// triangles, so it serves any primitive.
#pragma once

#include <cmath>
#include <cstddef>
#include <span>
#include <stdexcept>
#include <string>

#include "bvhlab/bvh.h"
#include "bvhlab/geometry.h"

namespace bvhlab {

struct BuildParams {
    int bins = 32;              // candidate split planes per axis are bins - 1
    int min_leaf_size = 1;      // a node with at most this many primitives is always a leaf
    int max_leaf_size = 8;      // a node with more primitives is always split
    bool always_split = false;  // split down to max_leaf_size, never weighing a split against a leaf
    CostConstants costs;
    std::size_t parallel_threshold = 4096;  // nodes at least this large bin and recurse in parallel

    // Throws std::invalid_argument naming the offending field and value.
    void validate() const {
        auto fail = [](const std::string& field, const std::string& why) {
            throw std::invalid_argument("build parameter '" + field + "' " + why);
        };
        if (bins < 2 || bins > 256) fail("bins", "must be in [2, 256], got " + std::to_string(bins));
        if (min_leaf_size < 1) fail("min_leaf_size", "must be >= 1, got " + std::to_string(min_leaf_size));
        if (max_leaf_size < min_leaf_size)
            fail("max_leaf_size", "must be >= min_leaf_size (" + std::to_string(min_leaf_size) + "), got " +
                                      std::to_string(max_leaf_size));
        if (!(costs.c_box >= 0.0f) || !(costs.c_tri > 0.0f) || std::isinf(costs.c_box) || std::isinf(costs.c_tri))
            fail("c_box/c_tri", "must be finite, c_box >= 0 and c_tri > 0");
    }
};

// Builds the tree over `boxes`; primitives go left or right by the centre of their box. The
// result is the same for every thread count; `threads` <= 0 means all cores.
[[nodiscard]] Bvh build_sah(std::span<const Aabb> boxes, const BuildParams& params = {}, int threads = 0);

}  // namespace bvhlab
