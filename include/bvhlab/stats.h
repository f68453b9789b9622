// Per-ray traversal counters. The traversal kernel takes the counter type as a template
// parameter: with NoStats every count compiles away, so the fast path pays nothing.
#pragma once

#include <cstdint>

#include "bvhlab/bvh.h"

namespace bvhlab {

struct TraversalStats {
    std::uint32_t box_tests = 0;        // ray-box tests (the root's own included)
    std::uint32_t triangle_tests = 0;   // ray-triangle tests
    std::uint32_t interior_visits = 0;  // interior nodes entered (each costs two box tests)
    std::uint32_t leaf_visits = 0;      // leaves entered

    void box(std::uint32_t n) { box_tests += n; }
    void interior() { ++interior_visits; }
    void leaf() { ++leaf_visits; }
    void triangle() { ++triangle_tests; }
    void triangles(std::uint32_t n) { triangle_tests += n; }

    // The measured cost of the cost model: C_box box tests + C_tri triangle tests.
    [[nodiscard]] double cost(const CostConstants& c) const {
        return double(c.c_box) * box_tests + double(c.c_tri) * triangle_tests;
    }
};
static_assert(sizeof(TraversalStats) == 4 * sizeof(std::uint32_t));

struct NoStats {
    void box(std::uint32_t) {}
    void interior() {}
    void leaf() {}
    void triangle() {}
    void triangles(std::uint32_t) {}
};

}  // namespace bvhlab
