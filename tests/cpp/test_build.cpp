#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <thread>
#include <vector>

#include "bvhlab/build.h"
#include "bvhlab/clip.h"
#include "bvhlab/reinsert.h"
#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

struct Boxes {
    std::vector<Aabb> boxes;
};

Boxes boxes_of(const test::Soup& s) {
    Boxes b;
    for (std::size_t f = 0; f < s.faces.size(); ++f) b.boxes.push_back(s.mesh().triangle(f).bounds());
    return b;
}

void check_invariants(const Bvh& bvh, const Boxes& in, const BuildParams& params) {
    std::vector<int> seen(in.boxes.size(), 0);
    bvh.for_each_node([&](std::uint32_t i, int) {
        const Node& n = bvh.nodes[i];
        if (n.is_leaf()) {
            EXPECT_LE(n.count, std::uint32_t(params.max_leaf_size));
            Aabb leaf;
            for (std::uint32_t k = n.first; k < n.first + n.count; ++k) {
                ++seen[bvh.prim_ids[k]];
                leaf.extend(in.boxes[bvh.prim_ids[k]]);
            }
            EXPECT_TRUE(n.bounds().contains(leaf));
        } else {
            EXPECT_EQ(n.first % 2, 0u) << "sibling pairs start a cache line";
            EXPECT_TRUE(n.bounds().contains(bvh.nodes[n.first].bounds()));
            EXPECT_TRUE(n.bounds().contains(bvh.nodes[n.first + 1].bounds()));
        }
    });
    for (std::size_t p = 0; p < seen.size(); ++p) EXPECT_EQ(seen[p], 1) << "primitive " << p;
}

bool same_tree(const Bvh& a, const Bvh& b) {
    if (a.nodes.size() != b.nodes.size() || a.prim_ids != b.prim_ids) return false;
    for (std::size_t i = 0; i < a.nodes.size(); ++i)
        if (std::memcmp(&a.nodes[i], &b.nodes[i], sizeof(Node)) != 0) return false;
    return true;
}

}  // namespace

TEST(Build, InvariantsOnRandomSoups) {
    for (std::uint32_t seed = 1; seed <= 20; ++seed) {
        const auto soup = test::random_soup(seed, int(seed) * 37);
        const Boxes in = boxes_of(soup);
        BuildParams params;
        params.bins = 4 + int(seed % 13);
        params.max_triangles_per_leaf = 1;
        params.max_leaf_size = 1 + int(seed % 6);
        params.always_split = seed % 2 == 0;
        const Bvh bvh = build(in.boxes, params, nullptr, 1);
        check_invariants(bvh, in, params);
        EXPECT_GT(bvh.sah_cost(), 0.0);
        EXPECT_LE(bvh.depth(), kTraversalStackSize);
    }
}

// SAH's planes are swept on all three axes at once in vector lanes; the same P given as a custom
// probability goes through the general sweep, axis by axis: the two must choose alike.
TEST(Build, SahSweptInLanesChoosesAsTheGeneralSweep) {
    const auto half_area = [](const Aabb& b) {
        const float ex = b.hi.x - b.lo.x, ey = b.hi.y - b.lo.y, ez = b.hi.z - b.lo.z;
        return ex >= 0.0f ? ex * ey + ey * ez + ez * ex : 0.0f;
    };
    for (std::uint32_t seed = 1; seed <= 24; ++seed) {
        const auto soup = test::random_soup(seed, 50 + int(seed) * 61);
        Boxes in = boxes_of(soup);
        if (seed % 4 == 0)  // flat: no spread on z, every centre in one z bin
            for (Aabb& b : in.boxes) b.lo.z = b.hi.z = 0.5f;
        Aabb root;
        for (const Aabb& b : in.boxes) root.extend(b);
        const double inv_root = 1.0 / std::max(double(half_area(root)), 1e-300);
        const BoxProbabilityFunction sah = [&](std::span<const Aabb> boxes, std::span<double> out) {
            for (std::size_t i = 0; i < boxes.size(); ++i) out[i] = half_area(boxes[i]) * inv_root;
        };
        BuildParams params;
        params.bins = 2 + int(seed % 40);  // from two planes to more than the default
        params.max_triangles_per_leaf = 1 + int(seed % 3);
        const Bvh lanes = build(in.boxes, params, nullptr, 1);
        params.heuristic = Heuristic::custom;
        const Bvh general = build(in.boxes, params, nullptr, 1, nullptr, &sah);
        EXPECT_TRUE(same_tree(lanes, general)) << "seed " << seed;
    }
}

TEST(Build, SameTreeForAnyThreadCount) {
    const auto soup = test::random_soup(7, 60000);
    const Boxes in = boxes_of(soup);
    BuildParams params;
    params.parallel_threshold = 1024;  // make both thread counts take the parallel paths
    const Bvh one = build(in.boxes, params, nullptr, 1);
    const Bvh two = build(in.boxes, params, nullptr, 2);
    const Bvh all = build(in.boxes, params, nullptr, 0);
    check_invariants(two, in, params);
    EXPECT_TRUE(same_tree(one, two));
    EXPECT_TRUE(same_tree(one, all));
}

// A build's temporaries come from blocks earlier builds gave back (src/scratch.h), holding what
// those builds left there: a tree must not depend on it, nor on builds running at once.
TEST(Build, ReusedBuildMemoryGivesTheSameTrees) {
    const Boxes first = boxes_of(test::random_soup(3, 30000));
    BuildParams params;
    params.parallel_threshold = 1024;
    release_build_memory();
    const Bvh fresh = build(first.boxes, params, nullptr, 2);
    BuildParams other = params;  // another mesh, wide and with spatial splits: other leftovers
    other.spatial_splits = true;
    other.width = 8;
    (void)TriangleBvh(test::random_soup(4, 50000).mesh(), other, 2);
    EXPECT_TRUE(same_tree(fresh, build(first.boxes, params, nullptr, 2)));
    std::vector<Bvh> concurrent(4);
    std::vector<std::thread> threads;
    for (Bvh& out : concurrent) threads.emplace_back([&] { out = build(first.boxes, params, nullptr, 1); });
    for (std::thread& t : threads) t.join();
    for (const Bvh& b : concurrent) EXPECT_TRUE(same_tree(fresh, b));
    release_build_memory();
    EXPECT_TRUE(same_tree(fresh, build(first.boxes, params, nullptr, 2)));
}

// Without an observer and without slots for duplicates the tree is laid out in parallel; with
// one, node by node in the order it hears of them: the same layout either way.
TEST(Build, ParallelLayoutIsTheSequentialOne) {
    for (const std::size_t n : {1, 2, 3, 50, 40000}) {
        const Boxes in = boxes_of(test::random_soup(11, n));
        BuildParams params;
        params.parallel_threshold = 1024;
        BuildObserver listening;  // hears nothing, but makes the build lay the tree out in order
        const Bvh parallel = build(in.boxes, params, nullptr, 2);
        const Bvh sequential = build(in.boxes, params, nullptr, 2, &listening);
        check_invariants(parallel, in, params);
        EXPECT_TRUE(same_tree(parallel, sequential)) << n << " primitives";
    }
}

TEST(Build, IdenticalCentroidsFallBackToMedianSplits) {
    std::vector<Aabb> boxes(1000, Aabb{{0, 0, 0}, {1, 1, 1}});
    BuildParams params;
    params.max_leaf_size = 4;
    const Bvh bvh = build(boxes, params, nullptr, 1);
    bvh.for_each_node([&](std::uint32_t i, int) {
        if (bvh.nodes[i].is_leaf()) { EXPECT_LE(bvh.nodes[i].count, 4u); }
    });
    EXPECT_LE(bvh.depth(), 10);
}

TEST(Build, AlwaysSplitSplitsDownToLeafSize) {
    const auto soup = test::random_soup(3, 500);
    const Boxes in = boxes_of(soup);
    BuildParams params;
    params.max_triangles_per_leaf = 2;
    params.always_split = true;
    const Bvh bvh = build(in.boxes, params, nullptr, 1);
    bvh.for_each_node([&](std::uint32_t i, int) {
        if (bvh.nodes[i].is_leaf()) { EXPECT_LE(bvh.nodes[i].count, 2u); }
    });
}

TEST(Build, SahTerminationMakesCheaperTreesThanForcedSplitting) {
    const auto soup = test::random_soup(5, 3000);
    const Boxes in = boxes_of(soup);
    BuildParams sah;
    BuildParams forced;
    forced.max_triangles_per_leaf = forced.max_leaf_size = 1;
    const double c_sah = build(in.boxes, sah, nullptr, 1).sah_cost();
    const double c_forced = build(in.boxes, forced, nullptr, 1).sah_cost();
    EXPECT_LE(c_sah, c_forced * 1.0001);
}

TEST(Build, EmptyInputGivesEmptyTree) {
    const Bvh bvh = build({}, {}, nullptr, 1);
    EXPECT_TRUE(bvh.empty());
    EXPECT_EQ(bvh.node_count(), 0u);
}

TEST(Build, BadParametersAreNamed) {
    BuildParams p;
    p.bins = 1;
    try {
        p.validate();
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("bins"), std::string::npos);
    }
    p = {};
    p.max_leaf_size = 0;
    EXPECT_THROW(p.validate(), std::invalid_argument);
}

namespace {

struct Counting final : BuildObserver {
    std::vector<NodeInfo> nodes;
    int finished = 0;
    void on_node(const NodeInfo& n) override { nodes.push_back(n); }
    void on_finish(const Bvh&) override { ++finished; }
};

}  // namespace

TEST(Build, ObserverHearsOfEveryNodeInDepthFirstOrder) {
    const auto soup = test::random_soup(21, 2000);
    const Boxes in = boxes_of(soup);
    const PlaneArea area({5, 5, -2}, {0, 0, 1}, 12, 12, 20);
    for (const Heuristic h : {Heuristic::sah, Heuristic::pah}) {
        BuildParams params;
        params.heuristic = h;
        params.orientation = Orientation::facing;
        Counting observer;
        const Bvh bvh = build(in.boxes, params, &area, 2, &observer);
        EXPECT_EQ(observer.finished, 1);
        ASSERT_EQ(observer.nodes.size(), bvh.node_count());
        std::vector<std::uint32_t> order;
        bvh.for_each_node([&](std::uint32_t i, int) { order.push_back(i); });
        for (std::size_t k = 0; k < order.size(); ++k) {
            const NodeInfo& n = observer.nodes[k];
            EXPECT_EQ(n.index, order[k]);
            EXPECT_EQ(n.leaf, bvh.nodes[n.index].is_leaf());
            if (!n.leaf) {
                EXPECT_NE(n.strategy, SplitStrategy::leaf);
                EXPECT_GE(n.p_father, 0.0);
            }
        }
        // The same tree for one thread and two.
        Counting again;
        const Bvh one = build(in.boxes, params, &area, 1, &again);
        EXPECT_EQ(one.prim_ids, bvh.prim_ids);
        ASSERT_EQ(again.nodes.size(), observer.nodes.size());
        for (std::size_t k = 0; k < again.nodes.size(); ++k) {
            EXPECT_EQ(again.nodes[k].axis, observer.nodes[k].axis);
            EXPECT_EQ(again.nodes[k].p_left, observer.nodes[k].p_left);
        }
    }
}

TEST(Build, PahAndSpfhNeedAnArea) {
    const std::vector<Aabb> boxes(4, Aabb{{0, 0, 0}, {1, 1, 1}});
    BuildParams params;
    params.heuristic = Heuristic::pah;
    EXPECT_THROW((void)build(boxes, params, nullptr, 1), std::invalid_argument);
}

TEST(Reinsert, LowersTheCostByWhatItReportsAndKeepsTheTreeWellFormed) {
    const PlaneArea area({5, 5, -2}, {0.2f, 0.1f, 1}, 8, 8, 20);
    std::size_t moves = 0;
    for (std::uint32_t seed = 1; seed <= 12; ++seed) {
        const auto soup = test::random_soup(seed, 200 + 150 * int(seed), seed % 2 ? 1.0f : 3.0f);
        const Boxes in = boxes_of(soup);
        for (const Heuristic h : {Heuristic::sah, Heuristic::pah}) {
            BuildParams params;
            params.heuristic = h;
            params.bins = 4 + int(seed % 5);  // coarse bins leave room for moves
            params.max_triangles_per_leaf = 1 + int(seed % 3);
            Bvh bvh = build(in.boxes, params, &area, 1);
            const auto probability = build_probability(params, &area, bvh.nodes[0].bounds());
            const double built = bvh.predicted_cost(params.costs, probability);
            const ReinsertionResult r = reinsert(bvh, probability, params.costs, 1 + int(seed % 4), params.max_levels);
            check_invariants(bvh, in, params);
            EXPECT_NEAR(r.cost_before, built, 1e-9 * built);
            EXPECT_NEAR(r.cost_after, bvh.predicted_cost(params.costs, probability), 1e-9 * built);
            EXPECT_LE(r.cost_after, r.cost_before);
            if (r.moves > 0) {
                EXPECT_LT(r.cost_after, r.cost_before) << "seed " << seed;
            }
            moves += r.moves;
            ASSERT_EQ(r.origin.size(), bvh.nodes.size());
            EXPECT_EQ(r.origin[0], 0u) << "the root stays";
        }
    }
    EXPECT_GT(moves, 0u);
}

// Many small triangles and a few large ones, as in an architectural scene: a binned build
// leaves room for moves.
test::Soup mixed_soup(std::uint32_t seed, int small, int large) {
    test::Soup soup = test::random_soup(seed, small, 0.3f);
    const test::Soup big = test::random_soup(seed + 1, large, 8.0f);
    const auto base = std::uint32_t(soup.vertices.size());
    soup.vertices.insert(soup.vertices.end(), big.vertices.begin(), big.vertices.end());
    for (const Face& f : big.faces) soup.faces.push_back({f[0] + base, f[1] + base, f[2] + base});
    return soup;
}

TEST(Reinsert, NoLeafEndsBelowTheLevelLimit) {
    const auto soup = mixed_soup(5, 3000, 60);
    const Boxes in = boxes_of(soup);
    std::size_t moves = 0;  // of trees as deep as their limit
    int unbounded_deeper = 0;  // trees that would end deeper without the limit
    for (const int limit : {10, 12, 14}) {
        BuildParams params;
        params.max_triangles_per_leaf = 1;
        params.max_levels = limit;
        params.max_leaf_size = 1 << 20;
        Bvh bvh = build(in.boxes, params, nullptr, 1);
        const bool full = bvh.depth() == limit;
        const auto probability = build_probability(params, nullptr, bvh.nodes[0].bounds());
        Bvh unlimited = bvh;
        (void)reinsert(unlimited, probability, params.costs, 8, 100);
        unbounded_deeper += unlimited.depth() > limit;
        const ReinsertionResult r = reinsert(bvh, probability, params.costs, 8, params.max_levels);
        EXPECT_LE(bvh.depth(), limit);
        check_invariants(bvh, in, params);
        if (full) moves += r.moves;
    }
    EXPECT_GT(moves, 0u);
    EXPECT_GT(unbounded_deeper, 0);
}

TEST(Reinsert, BuildWithOptimizeIsTheSameForAnyThreadCountAndTellsTheObserver) {
    const auto soup = test::random_soup(8, 20000);
    const Boxes in = boxes_of(soup);
    const PlaneArea area({5, 5, -2}, {0, 0, 1}, 12, 12, 20);
    for (const Heuristic h : {Heuristic::sah, Heuristic::pah}) {
        BuildParams params;
        params.heuristic = h;
        params.optimize = 2;
        params.parallel_threshold = 256;
        Counting observer;
        const Bvh bvh = build(in.boxes, params, &area, 4, &observer);
        const Bvh one = build(in.boxes, params, &area, 1);
        EXPECT_TRUE(same_tree(bvh, one));
        check_invariants(bvh, in, params);
        EXPECT_EQ(observer.finished, 1);
        ASSERT_EQ(observer.nodes.size(), bvh.node_count());
        std::vector<std::uint32_t> order;
        bvh.for_each_node([&](std::uint32_t i, int) { order.push_back(i); });
        const auto probability = build_probability(params, &area, bvh.nodes[0].bounds());
        std::vector<std::uint32_t> count_of(bvh.nodes.size());
        for (const NodeInfo& n : observer.nodes) count_of[n.index] = n.count;
        std::size_t moved = 0;
        for (std::size_t k = 0; k < order.size(); ++k) {
            const NodeInfo& n = observer.nodes[k];
            const Node& node = bvh.nodes[order[k]];
            EXPECT_EQ(n.index, order[k]);
            EXPECT_EQ(n.leaf, node.is_leaf());
            EXPECT_EQ(n.p_father, probability(node.bounds()));
            EXPECT_EQ(n.bounds.lo.x, node.lo.x);
            if (node.is_leaf()) EXPECT_EQ(n.count, node.count);
            else EXPECT_EQ(n.count, count_of[node.first] + count_of[node.first + 1]);
            moved += n.strategy == SplitStrategy::reinsertion;
        }
        EXPECT_GT(moved, 0u);
        EXPECT_EQ(observer.nodes[0].count, in.boxes.size());
        BuildParams plain = params;
        plain.optimize = 0;
        const Bvh built = build(in.boxes, plain, &area, 1);
        EXPECT_LT(bvh.predicted_cost(params.costs, probability), built.predicted_cost(params.costs, probability));
    }
}

TEST(Spatial, TriangleSplitHoldsEachSideWhole) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-5.0f, 5.0f), w(0.0f, 1.0f);
    for (int trial = 0; trial < 4000; ++trial) {
        const float scale = trial % 7 == 0 ? 1e6f : 1.0f;  // large coordinates, crossings near zero
        const Triangle tri{
            {u(rng) * scale, u(rng), u(rng)}, {u(rng), u(rng) * scale, u(rng)}, {u(rng), u(rng), u(rng)}};
        Aabb box = tri.bounds();
        box.lo = box.lo + (box.hi - box.lo) * (0.3f * w(rng));  // a part of it, as a reference after splits
        const int axis = trial % 3;
        const float position = box.lo[axis] + (box.hi[axis] - box.lo[axis]) * w(rng);
        Aabb left, right;
        split_triangle(tri, box, axis, position, left, right);
        EXPECT_TRUE(left.empty() || (left.hi[axis] <= position && box.contains(left)));
        EXPECT_TRUE(right.empty() || (right.lo[axis] >= position && box.contains(right)));
        // Points of the triangle inside the box lie in the box of their side.
        for (int k = 0; k < 200; ++k) {
            double a = w(rng), b = w(rng);
            if (a + b > 1) a = 1 - a, b = 1 - b;
            Vec3 p;
            for (int c = 0; c < 3; ++c)
                p[c] = float(tri.v0[c] + a * (double(tri.v1[c]) - tri.v0[c]) + b * (double(tri.v2[c]) - tri.v0[c]));
            if (!box.contains(Aabb{p, p})) continue;
            EXPECT_TRUE((p[axis] <= position ? left : right).contains(Aabb{p, p})) << "trial " << trial;
        }
    }
}

namespace {

// Builds over the mixed soup's triangles with spatial splits.
Bvh spatial_build(const test::Soup& soup, const BuildParams& params, int threads, BuildObserver* observer = nullptr) {
    const Mesh mesh = soup.mesh();
    const Boxes in = boxes_of(soup);
    const ReferenceSplitter splitter = [&](std::uint32_t prim, const Aabb& box, int axis, float position, Aabb& l,
                                           Aabb& r) { split_triangle(mesh.triangle(prim), box, axis, position, l, r); };
    return build(in.boxes, params, nullptr, threads, observer, nullptr, &splitter);
}

}  // namespace

TEST(Spatial, DuplicatesWithinTheBudgetAndTheSameTreeForAnyThreadCount) {
    const auto soup = mixed_soup(9, 20000, 200);
    const Boxes in = boxes_of(soup);
    for (const float budget : {0.0f, 0.05f, 1.0f}) {
        BuildParams params;
        params.spatial_splits = true;
        params.reference_budget = budget;
        params.parallel_threshold = 512;
        Counting observer;
        const Bvh bvh = spatial_build(soup, params, 4, &observer);
        const Bvh one = spatial_build(soup, params, 1);
        EXPECT_TRUE(same_tree(bvh, one)) << budget;
        const std::size_t n = in.boxes.size();
        EXPECT_LE(bvh.prim_ids.size(), n + std::size_t(budget * float(n)));
        std::size_t spatial = 0;
        for (const NodeInfo& info : observer.nodes) spatial += info.strategy == SplitStrategy::spatial;
        if (budget == 0.0f) {
            EXPECT_EQ(bvh.prim_ids.size(), n);
            EXPECT_EQ(spatial, 0u);
        } else {
            EXPECT_GT(bvh.prim_ids.size(), n);
            EXPECT_GT(spatial, 0u);
        }
        // Every primitive is referenced; a leaf holds a primitive once; the leaves' boxes lie
        // inside the primitives' (clipped references) and within their parents'.
        std::vector<int> seen(n);
        bvh.for_each_node([&](std::uint32_t i, int) {
            const Node& node = bvh.nodes[i];
            if (!node.is_leaf()) {
                EXPECT_TRUE(node.bounds().contains(bvh.nodes[node.first].bounds()));
                EXPECT_TRUE(node.bounds().contains(bvh.nodes[node.first + 1].bounds()));
                return;
            }
            std::vector<std::uint32_t> ids(bvh.prim_ids.begin() + node.first,
                                           bvh.prim_ids.begin() + node.first + node.count);
            std::sort(ids.begin(), ids.end());
            EXPECT_EQ(std::adjacent_find(ids.begin(), ids.end()), ids.end());
            for (const std::uint32_t id : ids) ++seen[id];
        });
        for (std::size_t p = 0; p < n; ++p) EXPECT_GE(seen[p], 1) << p;
        BuildParams plain = params;
        plain.spatial_splits = false;
        const Bvh object = build(in.boxes, plain, nullptr, 1);
        if (budget > 0) {
            EXPECT_LT(bvh.sah_cost(params.costs), object.sah_cost(params.costs));
        }
    }
}

TEST(Spatial, NeedsASplitterAndCheckedParameters) {
    const auto soup = test::random_soup(1, 100);
    const Boxes in = boxes_of(soup);
    BuildParams params;
    params.spatial_splits = true;
    EXPECT_THROW((void)build(in.boxes, params, nullptr, 1), ParameterError);
    params.reference_budget = -1;
    EXPECT_THROW(params.validate(), ParameterError);
    params.reference_budget = 1;
    params.spatial_alpha = std::nanf("");
    EXPECT_THROW(params.validate(), ParameterError);
}
