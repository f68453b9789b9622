// The BVH2 layout: 32-byte nodes, the two children of a node side by side in one 64-byte
// cache line, pairs laid out in depth-first order, and a primitive index array.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <new>
#include <vector>

#include "bvhlab/geometry.h"

namespace bvhlab {

// A node's own box and either its children (count == 0: children at first and first + 1) or
// its primitives (count > 0: prim_ids[first, first + count)). The float layout
// {lo, first, hi, count} is what BoxRay::enter reads.
struct alignas(32) Node {
    Vec3 lo;
    std::uint32_t first = 0;
    Vec3 hi;
    std::uint32_t count = 0;

    [[nodiscard]] bool is_leaf() const { return count > 0; }
    [[nodiscard]] const float* box() const { return &lo.x; }
    [[nodiscard]] Aabb bounds() const { return {lo, hi}; }
};
static_assert(sizeof(Node) == 32);

namespace detail {
// `bytes` aligned to `align` (operator new); a block of several megabytes is also marked for
// transparent huge pages where the system has them (Linux: madvise), so that the kernel maps
// and zeroes it 2 MB at a time rather than a page a fault (src/bvh.cpp).
[[nodiscard]] void* allocate_aligned(std::size_t bytes, std::size_t align);
void free_aligned(void* block, std::size_t align) noexcept;
}  // namespace detail

// The allocator of the trees' large arrays: aligned, and huge pages for large ones.
template <class T, std::size_t Align>
struct AlignedAllocator {
    using value_type = T;
    template <class U>
    struct rebind {
        using other = AlignedAllocator<U, Align>;
    };
    AlignedAllocator() = default;
    template <class U>
    AlignedAllocator(const AlignedAllocator<U, Align>&) {}
    T* allocate(std::size_t n) { return static_cast<T*>(detail::allocate_aligned(n * sizeof(T), Align)); }
    void deallocate(T* p, std::size_t) { detail::free_aligned(p, Align); }
    bool operator==(const AlignedAllocator&) const { return true; }
};

// Cost constants of the cost model: one box test, one triangle test (the paper's 1 and 1.2),
// and the model's two terms, the one definition every tree's cost and every builder uses.
struct CostConstants {
    float c_box = 1.0f;
    float c_tri = 1.2f;

    // An interior node of `children` children, entered with probability p: their box tests.
    [[nodiscard]] double interior(int children, double p) const { return double(c_box) * children * p; }
    // A leaf of n primitives, entered with probability p: their tests.
    [[nodiscard]] double leaf(double n, double p) const { return double(c_tri) * n * p; }
};

// nodes[0] is the root; nodes[1] is padding so that every sibling pair starts a cache line.
// An empty BVH (no primitives) has no nodes.
struct Bvh {
    std::vector<Node, AlignedAllocator<Node, 64>> nodes;
    std::vector<std::uint32_t> prim_ids;

    [[nodiscard]] bool empty() const { return nodes.empty(); }
    [[nodiscard]] std::size_t node_count() const { return nodes.empty() ? 0 : nodes.size() - 1; }
    [[nodiscard]] std::size_t leaf_count() const;
    [[nodiscard]] int depth() const;  // levels below the root: a lone leaf has depth 0
    [[nodiscard]] std::size_t memory_bytes() const {
        return nodes.size() * sizeof(Node) + prim_ids.size() * sizeof(std::uint32_t);
    }
    // Visits every node once, parents before children, with its index and depth.
    void for_each_node(const std::function<void(std::uint32_t index, int depth)>& fn) const;

    // Predicted cost of a traversal that never stops early, with the root's own box test
    // counted: C_box P(root) + sum over interior nodes 2 C_box P(n) + sum over leaves
    // C_tri |leaf| P(leaf) (CostConstants). `probability` gives P of a box; with SA(box) /
    // SA(root) this is SAH.
    [[nodiscard]] double predicted_cost(const CostConstants& costs,
                                        const std::function<double(const Aabb&)>& probability) const;
    [[nodiscard]] double sah_cost(const CostConstants& costs = {}) const;
};

}  // namespace bvhlab
