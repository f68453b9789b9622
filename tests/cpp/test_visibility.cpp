#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <random>
#include <utility>
#include <vector>

#include "bvhlab/errors.h"
#include "bvhlab/query_build.h"
#include "bvhlab/visibility.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

// P_reach by its definition: the weights, in cell order, of the cells whose ray the scalar box
// test lets into the box on the segment up to its first hit.
double reach_by_definition(const Visibility& vis, const Aabb& box) {
    const std::vector<Ray> rays = vis.rays();
    const float corners[8] = {box.lo.x, box.lo.y, box.lo.z, 0, box.hi.x, box.hi.y, box.hi.z, 0};
    double reached = 0;
    for (std::size_t c = 0; c < rays.size(); ++c)
        if (BoxRay(rays[c]).enter(corners, 0.0f, vis.depth()[c]) != kInf) reached += vis.weight()[c];
    return reached;
}

}  // namespace

// The SIMD cell loop of Visibility::reach, with its tiles out of the box's reach skipped,
// counts exactly the cells the scalar test counts: random boxes (many behind a wall), flat
// boxes, boxes whose faces pass through a cell ray's origin or its first hit, the whole scene,
// on a raster whose rows are not a multiple of the lanes.
TEST(Visibility, ReachIsTheWeightOfTheCellsWhoseRayEntersTheBoxBeforeItsFirstHit) {
    test::Soup soup = test::random_soup(5, 400);
    // A wall across the middle, so that many tiles of cells are hidden from boxes behind it.
    const auto base = std::uint32_t(soup.vertices.size());
    soup.vertices.insert(soup.vertices.end(), {{1, 1, 4}, {9, 1, 4}, {9, 9, 4}, {1, 9, 4}});
    soup.faces.push_back({base, base + 1, base + 2});
    soup.faces.push_back({base, base + 2, base + 3});
    const Mesh mesh = soup.mesh();
    const PlaneArea plane({5, 5, -3}, {0.1f, 0.05f, 1}, 12, 11, 20);
    const PointArea eye({5, 5, -10}, {0, 0.1f, 1}, 70, 60, 1, 30);
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> pos(-2.0f, 12.0f), size(0.0f, 6.0f);
    std::uniform_int_distribution<int> pick(0, 2);
    for (const InfluenceArea* area : {static_cast<const InfluenceArea*>(&plane), static_cast<const InfluenceArea*>(&eye)}) {
        const Visibility vis(*area, mesh, 37);
        const std::vector<Ray> rays = vis.rays();
        std::uniform_int_distribution<std::size_t> cell(0, rays.size() - 1);
        Aabb scene;
        for (const Vec3& v : soup.vertices) scene.extend(v);
        std::vector<Aabb> boxes = {scene, {{-100, -100, -100}, {100, 100, 100}}};
        for (int i = 0; i < 300; ++i) {
            Aabb b;
            b.lo = {pos(rng), pos(rng), pos(rng)};
            b.hi = b.lo + Vec3{size(rng), size(rng), size(rng)};
            const int k = pick(rng);
            const std::size_t c = cell(rng);
            const Ray& r = rays[c];
            if (i % 3 == 1) b.hi[k] = b.lo[k];  // flat
            if (i % 3 == 2) {  // a face through a cell ray's origin, another through its first hit
                b.lo[k] = r.org[k];
                b.hi[k] = std::max(b.hi[k], b.lo[k]);
                const int k2 = (k + 1) % 3;
                b.hi[k2] = (r.org + r.dir * vis.depth()[c])[k2];
                b.lo[k2] = std::min(b.lo[k2], b.hi[k2]);
            }
            boxes.push_back(b);
        }
        double total = 0;
        for (const Aabb& b : boxes) {
            const double expected = reach_by_definition(vis, b);
            EXPECT_EQ(vis.reach(b), expected);
            total += expected;
        }
        EXPECT_GT(total, 1.0);  // the boxes do meet cell rays
    }
}

// The traced cost is the cells' measured costs weighted by their shares; a tree built for a
// query is the cheapest of its candidates by that cost, each the tree its P builds on its own
// (for any hits, its children ordered: order_for_any_hits), and the observer sees the kept
// tree's build.
TEST(Visibility, ATreeBuiltForAQueryIsItsCheapestCandidate) {
    test::Soup soup = test::random_soup(9, 600);
    const Mesh mesh = soup.mesh();
    const PlaneArea plane({5, 5, -3}, {0.1f, 0.05f, 1}, 12, 11, 20);
    const PointArea eye({5, 5, -10}, {0, 0.1f, 1}, 70, 60, 1, 30);
    const CostConstants costs;
    for (const InfluenceArea* area : {static_cast<const InfluenceArea*>(&plane), static_cast<const InfluenceArea*>(&eye)}) {
        const Visibility vis(*area, mesh, 40);
        for (const Mode mode : {Mode::closest, Mode::any}) {
            BuildParams params;
            params.heuristic = Heuristic::pah;
            params.width = 4;
            struct Count final : BuildObserver {
                std::size_t nodes = 0, finished = 0;
                void on_node(const NodeInfo&) override { ++nodes; }
                void on_finish(const Bvh&) override { ++finished; }
            } seen;
            const QueryTree built = build_for_query(mesh, params, mode, *area, vis, 2, &seen);
            EXPECT_EQ(seen.finished, 1u);
            EXPECT_EQ(seen.nodes, built.tree->bvh().nodes.size() - 1);  // the padding slot is no node
            const double kept = built.choice.predicted[std::size_t(built.choice.kept)];
            for (const double c : built.choice.predicted) EXPECT_LE(kept, c);
            // Each candidate on its own: the same predicted cost, and the kept one the same tree.
            const BoxProbabilityFunction reach = vis.reach_function();
            for (const QueryCandidate c : {QueryCandidate::reach, QueryCandidate::pah, QueryCandidate::sah}) {
                BuildParams p = params;
                p.heuristic = c == QueryCandidate::reach ? Heuristic::custom
                              : c == QueryCandidate::pah ? Heuristic::pah
                                                         : Heuristic::sah;
                const std::vector<Ray> cells = vis.rays();
                const TreeRefiner order = [&](Bvh& t, std::span<const Triangle> tris) {
                    (void)order_for_any_hits(t, tris, cells, vis.weight(), params.costs);
                };
                const TriangleBvh tree(mesh, p, 1, area, nullptr, std::nullopt,
                                       c == QueryCandidate::reach ? &reach : nullptr,
                                       mode == Mode::any ? &order : nullptr);
                const std::vector<Ray> rays = vis.rays();
                double by_hand = 0;
                for (std::size_t r = 0; r < rays.size(); ++r) {
                    TraversalStats s;
                    (void)(mode == Mode::closest ? tree.intersect<Mode::closest>(rays[r], s)
                                                 : tree.intersect<Mode::any>(rays[r], s));
                    by_hand += vis.weight()[r] * s.cost(costs);
                }
                EXPECT_NEAR(vis.traced_cost(tree, mode, costs, 1), by_hand, 1e-9 * by_hand);
                EXPECT_NEAR(built.choice.predicted[std::size_t(c)], by_hand, 1e-9 * by_hand);
                if (c == built.choice.kept) {
                    const auto& mine = tree.bvh().nodes;
                    const auto& kept_nodes = built.tree->bvh().nodes;
                    ASSERT_EQ(mine.size(), kept_nodes.size());
                    EXPECT_EQ(std::memcmp(mine.data(), kept_nodes.data(), mine.size() * sizeof(mine[0])), 0);
                }
            }
        }
        BuildParams sah;
        EXPECT_THROW((void)build_for_query(mesh, sah, Mode::closest, *area, vis), ParameterError);
        BuildParams pah;
        pah.heuristic = Heuristic::pah;
        EXPECT_THROW((void)build_for_query(mesh, pah, Mode::all, *area, vis), ParameterError);
    }
}

// Ordering a binary tree's children for any hits swaps only sibling pairs, answers as before
// (closest hits to the bit, any hits found where they were, in the binary tree and the wide one
// made from it), and never raises the rays' traced any-hit cost through the binary tree; a tree
// built for any hits has its candidates ordered so.
TEST(Visibility, ChildrenOrderedForAnyHitsCostNoMoreAndAnswerAlike) {
    test::Soup soup = test::random_soup(13, 800);
    const auto base = std::uint32_t(soup.vertices.size());  // a wall: rays it stops end early
    soup.vertices.insert(soup.vertices.end(), {{0, 0, 6}, {10, 0, 6}, {10, 10, 6}, {0, 10, 6}});
    soup.faces.push_back({base, base + 1, base + 2});
    soup.faces.push_back({base, base + 2, base + 3});
    const Mesh mesh = soup.mesh();
    const PointArea eye({5, 5, -10}, {0, 0.1f, 1}, 70, 60, 1, 30);
    const PlaneArea plane({5, 5, -3}, {0.1f, 0.05f, 1}, 12, 11, 20);
    std::size_t swapped_somewhere = 0;
    for (const InfluenceArea* area : {static_cast<const InfluenceArea*>(&eye), static_cast<const InfluenceArea*>(&plane)}) {
        const Visibility vis(*area, mesh, 48);
        const std::vector<Ray> cells = vis.rays();
        for (const auto& [h, width] : {std::pair{Heuristic::sah, 2}, std::pair{Heuristic::pah, 2},
                                      std::pair{Heuristic::pah, 8}}) {
            BuildParams params;
            params.heuristic = h;
            params.width = width;
            const TriangleBvh plain(mesh, params, 1, area);
            std::vector<std::uint32_t> swapped;
            const TreeRefiner refine = [&](Bvh& tree, std::span<const Triangle> tris) {
                const Bvh before = tree;
                swapped = order_for_any_hits(tree, tris, cells, vis.weight(), params.costs);
                ASSERT_EQ(tree.nodes.size(), before.nodes.size());
                std::vector<char> moved(tree.nodes.size(), 0);
                for (const std::uint32_t a : swapped) {
                    moved[a] = moved[a + 1] = 1;
                    EXPECT_EQ(std::memcmp(&tree.nodes[a], &before.nodes[a + 1], sizeof(Node)), 0);
                    EXPECT_EQ(std::memcmp(&tree.nodes[a + 1], &before.nodes[a], sizeof(Node)), 0);
                }
                for (std::size_t i = 0; i < moved.size(); ++i)
                    if (!moved[i]) {
                        EXPECT_EQ(std::memcmp(&tree.nodes[i], &before.nodes[i], sizeof(Node)), 0) << i;
                    }
                EXPECT_EQ(tree.prim_ids, before.prim_ids);
            };
            const TriangleBvh ordered(mesh, params, 1, area, nullptr, std::nullopt, nullptr, &refine);
            swapped_somewhere += swapped.size();
            const CostConstants costs;
            if (width == 2) {
                EXPECT_LE(vis.traced_cost(ordered, Mode::any, costs, 1), vis.traced_cost(plain, Mode::any, costs, 1));
            }
            std::vector<Ray> rays = Visibility(*area, mesh, 21).rays();  // the area's, between the cells
            for (const Ray& r : test::random_rays(3, 300)) rays.push_back(r);
            for (const Ray& ray : rays) {
                NoStats none;
                const Hit a = plain.intersect<Mode::closest>(ray, none), b = ordered.intersect<Mode::closest>(ray, none);
                EXPECT_TRUE(a.prim == b.prim && a.t == b.t && a.u == b.u && a.v == b.v);
                EXPECT_EQ(plain.intersect<Mode::any>(ray, none).found(), ordered.intersect<Mode::any>(ray, none).found());
            }
        }
        // The build for any hits: its kept candidate costs what it was predicted to, no more
        // than the same candidate unordered.
        BuildParams pah;
        pah.heuristic = Heuristic::pah;
        pah.width = 2;
        const QueryTree built = build_for_query(mesh, pah, Mode::any, *area, vis, 1);
        const double kept = built.choice.predicted[std::size_t(built.choice.kept)];
        EXPECT_NEAR(vis.traced_cost(*built.tree, Mode::any, pah.costs, 1), kept, 1e-9 * kept);
        const TriangleBvh unordered_pah(mesh, pah, 1, area);
        EXPECT_LE(built.choice.predicted[std::size_t(QueryCandidate::pah)],
                  vis.traced_cost(unordered_pah, Mode::any, pah.costs, 1));
    }
    EXPECT_GT(swapped_somewhere, 0u);
}
