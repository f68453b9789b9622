// The cost-driven collapse of a binary tree into a wide one (docs/wide.md), after Ylitie,
// Karras and Laine, "Efficient Incoherent Ray Traversal on GPUs Through Compressed Wide BVHs"
// (HPG 2017): bottom up, for each binary node n and each budget j <= N, the cheapest way to
// hand n's subtree to a wide parent as at most j children.
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "bvhlab/lanes.h"
#include "bvhlab/wide_bvh.h"
#include "parallel.h"
#include "scratch.h"

namespace bvhlab {
namespace {

template <int N>
class Collapser {
public:
    // Every entry of the tables is written before it is read (children before parents): no zeroing.
    Collapser(const Bvh& bvh, const CostConstants& costs, const CollapseParams& params)
        : bvh_(bvh), costs_(costs), params_(params), p_(bvh.nodes.size()), begin_(bvh.nodes.size()),
          count_(bvh.nodes.size()), cost_(bvh.nodes.size() * N), choice_(bvh.nodes.size() * N),
          leaf_(bvh.nodes.size()), leaves_(bvh.nodes.size()) {}

    WideBvh<N> run(const std::function<double(const Aabb&)>& probability) {
        const auto& nodes = bvh_.nodes;
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nodes.size(), 1024), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) p_[i] = i == 1 ? 0.0 : probability(nodes[i].bounds());
        });
        solve_below(0, 0);
        WideBvh<N> out;
        const Node& root = nodes[0];
        out.root = root;
        out.nodes.reserve(root.is_leaf() ? 1 : count_nodes(0));
        if (root.is_leaf()) {
            WideNode<N>& w = out.nodes.emplace_back(empty_node());
            set_slot(w, 0, 0);
        } else {
            out.nodes.push_back(empty_node());
            emit(out, 0, 0);
        }
        return out;
    }

private:
    // cost_[n * N + j - 1]: C(n, j), the cheapest hand-over of n's subtree as at most j
    // children. choice_ at the same place: for j = 1, unused; for j >= 2, 0 when C(n, j) is
    // C(n, 1) (one child), else k: k children from the left subtree and j - k from the right.
    float& cost(std::uint32_t n, int j) { return cost_[std::size_t(n) * N + std::size_t(j - 1)]; }
    std::uint8_t& choice(std::uint32_t n, int j) { return choice_[std::size_t(n) * N + std::size_t(j - 1)]; }

    // Node n once its subtree is solved, bottom up; the subtrees of the top levels in parallel
    // (each node's entries are its own: the answer does not depend on the split of the work).
    void solve_below(std::uint32_t n, int depth) {
        const Node& node = bvh_.nodes[n];
        if (!node.is_leaf()) {
            const std::uint32_t l = node.first;
            if (depth < kParallelLevels) {
                tbb::parallel_invoke([&] { solve_below(l, depth + 1); }, [&] { solve_below(l + 1, depth + 1); });
            } else {
                solve_below(l, depth + 1);
                solve_below(l + 1, depth + 1);
            }
        }
        solve(n);
    }
    static constexpr int kParallelLevels = 10;

    void solve(std::uint32_t n) {
        const Node& node = bvh_.nodes[n];
        const double p = p_[n];
        if (node.is_leaf()) {  // a leaf of the binary tree stays one
            begin_[n] = node.first;
            count_[n] = node.count;
            leaf_[n] = 1;
            leaves_[n] = 1;
            for (int j = 1; j <= N; ++j) {
                cost(n, j) = float(costs_.leaf(node.count, p));
                choice(n, j) = 0;
            }
            return;
        }
        const std::uint32_t l = node.first, r = node.first + 1;
        // The two children's slots lie side by side, in either order (order_for_any_hits may
        // have swapped the children).
        begin_[n] = std::min(begin_[l], begin_[r]);
        count_[n] = count_[l] + count_[r];
        // D(n, j): the two subtrees share j children. A subtree of L leaves can take no more
        // than L children (C(n, j) is C(n, L) for j > L), so only useful shares are tried.
        const int left_leaves = leaves_[l], right_leaves = leaves_[r];
        const int most = std::min(N, left_leaves + right_leaves);
        leaves_[n] = std::uint8_t(most);
        // All budgets at once, budget j in lane j - 1: for each k in increasing order, C(l, k) +
        // C(r, j - k) where the share is useful (1 <= k <= L, 1 <= j - k <= R, j <= most), a
        // lane taking it only where it is strictly cheaper: the smallest k on ties.
        using F = typename Lanes<N>::F;
        using I = typename Lanes<N>::I;
        I budget;
        for (int j = 0; j < N; ++j) budget[j] = j + 1;
        float right_row[2 * N];  // lane j - 1 of the load at right_row + N - k: C(r, j - k)
        std::fill_n(right_row, N, std::numeric_limits<float>::infinity());
        std::copy_n(&cost(r, 1), N, right_row + N);
        F split = splat<N>(std::numeric_limits<float>::infinity());
        I split_k{};
        for (int k = 1, last = std::min(left_leaves, N - 1); k <= last; ++k) {
            const F c = splat<N>(cost(l, k)) + load_lanes<N>(right_row + N - k);
            const I rest = budget - k;
            const I take = (rest >= 1) & (rest <= right_leaves) & (budget <= most) & (c < split);
            split = take ? c : split;
            split_k = take ? I{} + k : split_k;
        }
        // Budgets past `most` share as `most` does.
        split = budget > most ? splat<N>(split[most - 1]) : split;
        split_k = budget > most ? I{} + split_k[most - 1] : split_k;
        // A wide node's visit is priced as node_cost box tests, whatever its fill.
        const double as_node = costs_.interior(1, params_.node_cost * p) + split[N - 1];
        const double as_leaf = count_[n] <= std::uint32_t(params_.max_leaf_size) ? costs_.leaf(count_[n], p)
                                                                                  : std::numeric_limits<double>::infinity();
        leaf_[n] = as_leaf <= as_node;
        const auto one = float(std::min(as_leaf, as_node));
        cost(n, 1) = one;
        choice(n, 1) = std::uint8_t(split_k[N - 1]);  // for j = 1: how the node's own children are shared
        for (int j = 2; j <= N; ++j) {
            const bool single = one <= split[j - 1];
            cost(n, j) = single ? one : split[j - 1];
            choice(n, j) = single ? 0 : std::uint8_t(split_k[j - 1]);
        }
    }

    static WideNode<N> empty_node() {
        WideNode<N> w;
        for (int i = 0; i < N; ++i) {
            for (int k = 0; k < 3; ++k) {
                w.bounds[2 * k][i] = kInf;
                w.bounds[2 * k + 1][i] = -kInf;
            }
            w.first[i] = kEmptySlot;
            w.count[i] = 0;
        }
        return w;
    }

    void set_slot(WideNode<N>& w, int i, std::uint32_t n) const {
        const Node& b = bvh_.nodes[n];
        for (int k = 0; k < 3; ++k) {
            w.bounds[2 * k][i] = b.lo[k];
            w.bounds[2 * k + 1][i] = b.hi[k];
        }
        w.first[i] = begin_[n];
        w.count[i] = count_[n];
    }

    // The binary nodes that become the children of a wide node: n's subtree as at most j.
    void gather(std::uint32_t n, int j, std::uint32_t* pieces, int& k) {
        const std::uint8_t c = choice(n, j);
        if (j == 1 || c == 0) {
            pieces[k++] = n;
            return;
        }
        const std::uint32_t l = bvh_.nodes[n].first;
        gather(l, c, pieces, k);
        gather(l + 1, j - c, pieces, k);
    }

    // The binary nodes that become the children of the wide node for binary node n (interior);
    // returns how many.
    int children_of(std::uint32_t n, std::uint32_t* pieces) {
        int k = 0;
        const std::uint32_t l = bvh_.nodes[n].first;
        const int left = choice(n, 1);
        gather(l, left, pieces, k);
        gather(l + 1, N - left, pieces, k);
        return k;
    }

    // How many wide nodes emit(n) makes: n's and those below it (emit's walk, counting), so
    // that the nodes are allocated once: grown a node at a time, the vector's reallocations
    // were a third of the collapse's time (Sponza, one thread) and all of it on one thread.
    std::size_t count_nodes(std::uint32_t n) {
        std::uint32_t pieces[N];
        const int k = children_of(n, pieces);
        std::size_t made = 1;
        for (int i = 0; i < k; ++i)
            if (!leaf_[pieces[i]]) made += count_nodes(pieces[i]);
        return made;
    }

    // Writes the wide node for binary node n (interior) and those below it. The interior
    // children of a node are written side by side, before any of their own children, so the
    // children a ray meets lie together in memory.
    void emit(WideBvh<N>& out, std::uint32_t n, std::uint32_t index) {
        std::uint32_t pieces[N];
        const int k = children_of(n, pieces);
        std::uint32_t children[N];
        for (int i = 0; i < k; ++i) {
            set_slot(out.nodes[index], i, pieces[i]);
            if (leaf_[pieces[i]]) continue;
            children[i] = std::uint32_t(out.nodes.size());
            out.nodes.push_back(empty_node());
            out.nodes[index].first[i] = children[i];
            out.nodes[index].count[i] = 0;
        }
        for (int i = 0; i < k; ++i)
            if (!leaf_[pieces[i]]) emit(out, pieces[i], children[i]);
    }

    const Bvh& bvh_;
    const CostConstants& costs_;
    const CollapseParams& params_;
    detail::ScratchArray<double> p_;
    detail::ScratchArray<std::uint32_t> begin_, count_;  // each binary node's range of primitive slots
    detail::ScratchArray<float> cost_;
    detail::ScratchArray<std::uint8_t> choice_;
    detail::ScratchArray<std::uint8_t> leaf_;    // C(n, 1) makes n a leaf
    detail::ScratchArray<std::uint8_t> leaves_;  // binary leaves below n, at most N
};

}  // namespace

void CollapseParams::validate() const {
    if (!(node_cost >= 0) || std::isinf(node_cost))
        throw ParameterError("build parameter 'collapse_node_cost' must be finite and >= 0, got " +
                                    std::to_string(node_cost));
    if (max_leaf_size < 1)
        throw ParameterError("build parameter 'collapse_leaf_size' must be >= 1, got " +
                                    std::to_string(max_leaf_size));
}

template <int N>
WideBvh<N> collapse(const Bvh& bvh, const std::function<double(const Aabb&)>& probability,
                    const CostConstants& costs, const CollapseParams& params, int threads) {
    params.validate();
    if (bvh.empty()) return {};
    WideBvh<N> out;
    detail::run_with_threads(threads, [&] { out = Collapser<N>(bvh, costs, params).run(probability); });
    return out;
}

template WideBvh<4> collapse<4>(const Bvh&, const std::function<double(const Aabb&)>&, const CostConstants&,
                                   const CollapseParams&, int);
template WideBvh<8> collapse<8>(const Bvh&, const std::function<double(const Aabb&)>&, const CostConstants&,
                                   const CollapseParams&, int);

}  // namespace bvhlab
