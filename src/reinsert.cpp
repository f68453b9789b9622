#include "bvhlab/reinsert.h"

#include <algorithm>
#include <numeric>

namespace bvhlab {
namespace {

constexpr std::uint32_t kNone = 0xffffffffu;
// The share of the nodes a round tries to move, those of largest P first. Only interior nodes
// move: moving single leaves lowers the binary tree's cost as much, but scatters the small
// leaves the collapse into a wide tree would have gathered (on Sponza the 8-wide tree then
// traced a camera's rays 8% slower; moving interior nodes only, 6% faster).
constexpr double kRoundShare = 0.05;
// A move must lower the cost by more than this share of what it saves, so that rounding in P
// never makes a subtree move back and forth.
constexpr double kMinRelativeGain = 1e-6;

struct TreeNode {
    Aabb box;
    double p = 0;  // P(box)
    std::uint32_t parent = kNone;
    std::uint32_t child[2] = {kNone, kNone};
    std::uint32_t first = 0, count = 0;  // a leaf's primitives (count > 0)
    int height = 0;                      // levels below: 0 for a leaf
    std::uint32_t origin = kNone;        // index in the tree as built, or kReinsertedNode
    [[nodiscard]] bool leaf() const { return count > 0; }
};

Aabb merged(const Aabb& a, const Aabb& b) {
    Aabb m = a;
    m.extend(b);
    return m;
}

bool same(const Aabb& a, const Aabb& b) {
    return a.lo.x == b.lo.x && a.lo.y == b.lo.y && a.lo.z == b.lo.z && a.hi.x == b.hi.x && a.hi.y == b.hi.y &&
           a.hi.z == b.hi.z;
}

class Reinserter {
public:
    Reinserter(const Bvh& bvh, const std::function<double(const Aabb&)>& probability, const CostConstants& costs,
               int max_levels)
        : probability_(probability), costs_(costs), max_levels_(max_levels), nodes_(bvh.nodes.size()) {
        for (std::uint32_t i = 0; i < nodes_.size(); ++i) {
            if (i == 1) continue;
            const Node& n = bvh.nodes[i];
            TreeNode& t = nodes_[i];
            t.box = n.bounds();
            t.p = probability_(t.box);
            t.origin = i;
            if (n.is_leaf()) {
                t.first = n.first;
                t.count = n.count;
            } else {
                t.child[0] = n.first;
                t.child[1] = n.first + 1;
            }
        }
        // Parents precede their children in the builder's layout: heights from the back.
        for (std::uint32_t i = std::uint32_t(nodes_.size()); i-- > 0;) {
            if (i == 1 || nodes_[i].leaf()) continue;
            TreeNode& t = nodes_[i];
            for (const std::uint32_t c : t.child) nodes_[c].parent = i;
            t.height = 1 + std::max(nodes_[t.child[0]].height, nodes_[t.child[1]].height);
        }
    }

    [[nodiscard]] double cost() const {
        double sum = costs_.c_box * nodes_[0].p;
        for (std::uint32_t i = 0; i < nodes_.size(); ++i) {
            if (i == 1) continue;
            const TreeNode& t = nodes_[i];
            sum += t.leaf() ? costs_.leaf(t.count, t.p) : costs_.interior(2, t.p);
        }
        return sum;
    }

    // One round; returns the subtrees moved.
    std::size_t round() {
        std::vector<std::uint32_t> order;
        for (std::uint32_t i = 2; i < nodes_.size(); ++i)
            if (nodes_[i].parent != 0 && !nodes_[i].leaf()) order.push_back(i);
        const std::size_t take = std::max<std::size_t>(1, std::size_t(kRoundShare * double(nodes_.size())));
        const auto by_p = [&](std::uint32_t a, std::uint32_t b) {
            return nodes_[a].p > nodes_[b].p || (nodes_[a].p == nodes_[b].p && a < b);
        };
        if (order.size() > take) {
            std::nth_element(order.begin(), order.begin() + std::ptrdiff_t(take), order.end(), by_p);
            order.resize(take);
        }
        std::sort(order.begin(), order.end(), by_p);
        std::size_t moves = 0;
        for (const std::uint32_t n : order)
            if (nodes_[n].parent != 0 && move(n)) ++moves;
        return moves;
    }

    // Lays the tree out as the builder does, depth first with sibling pairs side by side.
    std::vector<std::uint32_t> flatten(Bvh& bvh) const {
        const std::vector<std::uint32_t> old_prims = bvh.prim_ids;
        bvh.nodes.assign(2, Node{});
        std::vector<std::uint32_t> origin(2, kNone);
        std::size_t prim = 0;
        struct Item {
            std::uint32_t tree, out;
        };
        std::vector<Item> stack{{0, 0}};
        while (!stack.empty()) {
            const Item item = stack.back();
            stack.pop_back();
            const TreeNode& t = nodes_[item.tree];
            Node& node = bvh.nodes[item.out];
            node.lo = t.box.lo;
            node.hi = t.box.hi;
            origin[item.out] = t.origin;
            if (t.leaf()) {
                node.first = std::uint32_t(prim);
                node.count = t.count;
                std::copy_n(old_prims.begin() + t.first, t.count, bvh.prim_ids.begin() + std::ptrdiff_t(prim));
                prim += t.count;
                continue;
            }
            const auto pair = std::uint32_t(bvh.nodes.size());
            node.first = pair;
            node.count = 0;
            bvh.nodes.resize(bvh.nodes.size() + 2);  // invalidates `node`
            origin.resize(bvh.nodes.size(), kNone);
            stack.push_back({t.child[1], pair + 1});
            stack.push_back({t.child[0], pair});
        }
        return origin;
    }

private:
    // What a node's box test costs the tree per unit of P: its children's box tests, and for
    // the root its own.
    [[nodiscard]] double weight(std::uint32_t a) const {
        return costs_.interior(2, 1.0) + (a == 0 ? double(costs_.c_box) : 0.0);
    }

    // Boxes, P and heights of `a` and its ancestors made right again; returns how much their
    // box tests cost less (negative: more).
    double refit(std::uint32_t a) {
        double saved = 0;
        for (; a != kNone; a = nodes_[a].parent) {
            TreeNode& t = nodes_[a];
            const TreeNode &l = nodes_[t.child[0]], &r = nodes_[t.child[1]];
            const Aabb box = merged(l.box, r.box);
            const int height = 1 + std::max(l.height, r.height);
            const bool moved = !same(box, t.box);
            if (!moved && height == t.height) break;
            t.height = height;
            if (!moved) continue;
            const double p = probability_(box);
            saved += weight(a) * (t.p - p);
            t.box = box;
            t.p = p;
        }
        return saved;
    }

    void replace_child(std::uint32_t parent, std::uint32_t old_child, std::uint32_t new_child) {
        TreeNode& t = nodes_[parent];
        t.child[t.child[0] == old_child ? 0 : 1] = new_child;
        nodes_[new_child].parent = parent;
    }

    // Takes subtree n (and its parent) out, and puts it back as the sibling of the node where
    // the tree costs least; true when that is not where it was.
    bool move(std::uint32_t n) {
        const std::uint32_t parent = nodes_[n].parent, grand = nodes_[parent].parent;
        const std::uint32_t sibling = nodes_[parent].child[nodes_[parent].child[0] == n ? 1 : 0];
        // What taking it out saves: the parent's box tests, and the ancestors' that shrink.
        replace_child(grand, parent, sibling);
        const double saved = costs_.interior(2, nodes_[parent].p) + refit(grand);
        const std::uint32_t target = best_place(n, saved * (1 - kMinRelativeGain));
        const bool moved = target != kNone && target != sibling;
        insert(n, parent, moved ? target : sibling);
        if (moved) nodes_[parent].origin = kReinsertedNode;
        return moved;
    }

    // The node to make n's sibling that costs less than `limit` (the cost of n's new parent
    // and of the ancestors that grow), by branch and bound from the root's children: a subtree
    // below x costs at least what the path to x costs plus n's new parent's box tests with
    // P(n)'s, as P of a box is at least P of a box inside it. kNone if none does.
    std::uint32_t best_place(std::uint32_t n, double limit) {
        const TreeNode& moving = nodes_[n];
        const double floor = costs_.interior(2, moving.p);
        std::vector<Entry>& heap = heap_;
        heap.clear();
        const TreeNode& root = nodes_[0];
        const double root_growth = weight(0) * (probability_(merged(root.box, moving.box)) - root.p);
        for (const std::uint32_t c : root.child) heap.push_back({root_growth, c, 1});
        std::make_heap(heap.begin(), heap.end());
        std::uint32_t best = kNone;
        double best_cost = limit;
        while (!heap.empty()) {
            std::pop_heap(heap.begin(), heap.end());
            const Entry e = heap.back();
            heap.pop_back();
            if (e.cost + floor >= best_cost) break;
            const TreeNode& x = nodes_[e.node];
            const double p_union = probability_(merged(x.box, moving.box));
            const double here = e.cost + costs_.interior(2, p_union);
            const bool fits = e.depth + 1 + std::max(moving.height, x.height) <= max_levels_;
            if (fits && here < best_cost) {
                best_cost = here;
                best = e.node;
            }
            if (x.leaf()) continue;
            const double below = e.cost + costs_.interior(2, p_union - x.p);
            if (below + floor >= best_cost) continue;
            for (const std::uint32_t c : x.child) {
                heap.push_back({below, c, e.depth + 1});
                std::push_heap(heap.begin(), heap.end());
            }
        }
        return best;
    }

    // Makes `spare` (n's old parent) the parent of n and `target`, in target's place.
    void insert(std::uint32_t n, std::uint32_t spare, std::uint32_t target) {
        const std::uint32_t above = nodes_[target].parent;
        replace_child(above, target, spare);
        TreeNode& q = nodes_[spare];
        q.child[0] = target;
        q.child[1] = n;
        nodes_[target].parent = spare;
        nodes_[n].parent = spare;
        const Aabb box = merged(nodes_[target].box, nodes_[n].box);
        if (!same(box, q.box)) {
            q.box = box;
            q.p = probability_(box);
        }
        q.height = 1 + std::max(nodes_[target].height, nodes_[n].height);
        refit(above);
    }

    // A place the search may put a subtree: beside `node`, at `depth`.
    struct Entry {
        double cost;  // of the ancestors' growth on the way to `node`
        std::uint32_t node;
        int depth;
        // std::*_heap keep the largest first: the cheapest is the "largest".
        bool operator<(const Entry& e) const { return cost > e.cost || (cost == e.cost && node > e.node); }
    };

    const std::function<double(const Aabb&)>& probability_;
    CostConstants costs_;
    int max_levels_;
    std::vector<TreeNode> nodes_;
    std::vector<Entry> heap_;  // the search's, kept between moves
};

}  // namespace

ReinsertionResult reinsert(Bvh& bvh, const std::function<double(const Aabb&)>& probability,
                           const CostConstants& costs, int rounds, int max_levels) {
    ReinsertionResult result;
    if (bvh.nodes.size() < 7) {  // the root, its children and a grandchild pair at least
        result.origin.resize(bvh.nodes.size());
        std::iota(result.origin.begin(), result.origin.end(), 0u);
        result.cost_before = result.cost_after = bvh.empty() ? 0 : bvh.predicted_cost(costs, probability);
        return result;
    }
    Reinserter tree(bvh, probability, costs, max_levels);
    result.cost_before = tree.cost();
    while (result.rounds < rounds) {
        ++result.rounds;
        const std::size_t moves = tree.round();
        result.moves += moves;
        if (moves == 0) break;
    }
    result.cost_after = tree.cost();
    result.origin = tree.flatten(bvh);
    return result;
}

}  // namespace bvhlab
