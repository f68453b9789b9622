#include "bvhlab/bvh.h"

#include <algorithm>
#include <cstdint>
#include <new>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace bvhlab {

namespace detail {

void* allocate_aligned(std::size_t bytes, std::size_t align) {
    void* block = ::operator new(bytes, std::align_val_t{align});
#if defined(__linux__) && defined(MADV_HUGEPAGE)
    // The whole 2 MB pages inside the block. Advice only: it changes how the block's pages are
    // mapped, not what they hold; where it is refused, the block has small pages.
    constexpr std::uintptr_t huge = std::uintptr_t(2) << 20;
    const auto first = (reinterpret_cast<std::uintptr_t>(block) + huge - 1) & ~(huge - 1);
    const auto last = (reinterpret_cast<std::uintptr_t>(block) + bytes) & ~(huge - 1);
    if (bytes >= 4 * huge && last > first)
        (void)madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
#endif
    return block;
}

void free_aligned(void* block, std::size_t align) noexcept { ::operator delete(block, std::align_val_t{align}); }

}  // namespace detail

void Bvh::for_each_node(const std::function<void(std::uint32_t, int)>& fn) const {
    if (nodes.empty()) return;
    struct Item {
        std::uint32_t index;
        int depth;
    };
    std::vector<Item> stack{{0, 0}};
    while (!stack.empty()) {
        const Item item = stack.back();
        stack.pop_back();
        fn(item.index, item.depth);
        const Node& node = nodes[item.index];
        if (!node.is_leaf()) {
            stack.push_back({node.first + 1, item.depth + 1});
            stack.push_back({node.first, item.depth + 1});
        }
    }
}

std::size_t Bvh::leaf_count() const {
    return std::size_t(std::count_if(nodes.begin(), nodes.end(), [](const Node& n) { return n.is_leaf(); }));
}

int Bvh::depth() const {
    int deepest = 0;
    for_each_node([&](std::uint32_t, int d) { deepest = std::max(deepest, d); });
    return deepest;
}

double Bvh::predicted_cost(const CostConstants& costs, const std::function<double(const Aabb&)>& probability) const {
    if (nodes.empty()) return 0.0;
    double cost = costs.interior(1, probability(nodes[0].bounds()));  // the root's own box test
    for_each_node([&](std::uint32_t i, int) {
        const Node& n = nodes[i];
        const double p = probability(n.bounds());
        cost += n.is_leaf() ? costs.leaf(n.count, p) : costs.interior(2, p);
    });
    return cost;
}

double Bvh::sah_cost(const CostConstants& costs) const {
    if (nodes.empty()) return 0.0;
    const double root_area = std::max(double(nodes[0].bounds().half_area()), 1e-300);
    return predicted_cost(costs, [&](const Aabb& b) { return double(b.half_area()) / root_area; });
}

}  // namespace bvhlab
