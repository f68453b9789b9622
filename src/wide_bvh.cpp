#include "bvhlab/wide_bvh.h"

#include <algorithm>

namespace bvhlab {

template <int N>
void WideBvh<N>::for_each_node(const std::function<void(std::uint32_t, const Aabb&, int)>& fn) const {
    if (nodes.empty()) return;
    struct Item {
        std::uint32_t index;
        Aabb box;
        int depth;
    };
    std::vector<Item> stack{{0, root.bounds(), 0}};
    while (!stack.empty()) {
        const Item item = stack.back();
        stack.pop_back();
        fn(item.index, item.box, item.depth);
        const WideNode<N>& node = nodes[item.index];
        for (int i = node.children() - 1; i >= 0; --i)
            if (node.count[i] == 0) stack.push_back({node.first[i], node.child_bounds(i), item.depth + 1});
    }
}

template <int N>
std::size_t WideBvh<N>::leaf_count() const {
    std::size_t leaves = 0;
    for (const WideNode<N>& node : nodes)
        for (int i = 0, k = node.children(); i < k; ++i) leaves += node.count[i] > 0;
    return leaves;
}

template <int N>
int WideBvh<N>::depth() const {
    int deepest = 0;
    for_each_node([&](std::uint32_t, const Aabb&, int d) { deepest = std::max(deepest, d); });
    return deepest;
}

template <int N>
double WideBvh<N>::predicted_cost(const CostConstants& costs,
                                  const std::function<double(const Aabb&)>& probability) const {
    if (nodes.empty()) return 0.0;
    double cost = costs.interior(1, probability(root.bounds()));  // the root's own box test
    for_each_node([&](std::uint32_t i, const Aabb& box, int) {
        const WideNode<N>& node = nodes[i];
        const int k = node.children();
        cost += costs.interior(k, probability(box));
        for (int c = 0; c < k; ++c)
            if (node.count[c] > 0) cost += costs.leaf(node.count[c], probability(node.child_bounds(c)));
    });
    return cost;
}

template struct WideBvh<4>;
template struct WideBvh<8>;

}  // namespace bvhlab
