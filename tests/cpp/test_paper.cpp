// The original program's behaviours (paper.h): where they agree with the exact model they must
// give its answers, and where they differ, differ as the original did.
#include <gtest/gtest.h>

#include <random>

#include "bvhlab/paper.h"
#include "bvhlab/reference.h"
#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

using namespace bvhlab;

TEST(Paper, ProbabilityIsTheExactOneForBoxesInsideTheWindowAndDepth) {
    const PlaneArea plane({0, 0, -5}, {0.2f, -0.1f, 1}, 8, 6, 20);
    const PointArea point({0, 0, -5}, {0.1f, 0.05f, 1}, 70, 50, 1, 40);
    std::mt19937 rng(3);
    // Boxes whose projections stay clear of the window's edges (the original accepts edge
    // crossings within 0.01 of a segment, which changes a polygon that touches the border).
    std::uniform_real_distribution<float> c(-0.8f, 0.8f), s(0.05f, 0.5f);
    for (int i = 0; i < 200; ++i) {
        const Vec3 lo{c(rng), c(rng), c(rng) + 2}, size{s(rng), s(rng), s(rng)};
        const Aabb box{lo, lo + size};
        EXPECT_NEAR(paper_probability(plane, box), plane.probability(box), 1e-5) << i;
        EXPECT_NEAR(paper_probability(point, box), point.probability(box), 1e-5) << i;
    }
}

TEST(Paper, ProbabilityFollowsTheOriginalWhereItIsNotExact) {
    const PlaneArea plane({0, 0, -5}, {0, 0, 1}, 2, 2, 20);
    // A box over the whole window is 1, one beside it 0, one beyond the depth still counts.
    EXPECT_DOUBLE_EQ(paper_probability(plane, {{-5, -5, 0}, {5, 5, 1}}), 1.0);
    EXPECT_DOUBLE_EQ(paper_probability(plane, {{3, 3, 0}, {4, 4, 1}}), 0.0);
    EXPECT_NEAR(paper_probability(plane, {{-0.5f, -0.5f, 30}, {0.5f, 0.5f, 31}}), 0.25, 1e-6);
    EXPECT_EQ(plane.probability({{-0.5f, -0.5f, 30}, {0.5f, 0.5f, 31}}), 0.0);
    // The eye inside the box's slabs sees nothing: P = 0 (the exact P is 1).
    const PointArea point({0, 0, 0}, {0, 0, 1}, 60, 60, 0.5f, 10);
    const Aabb around{{-1, -1, -1}, {1, 1, 3}};
    EXPECT_EQ(paper_probability(point, around), 0.0);
    EXPECT_GT(point.probability(around), 0.99);
}

TEST(Paper, BuilderSplitsToOneTriangleAndTracesExactly) {
    auto soup = test::random_soup(11, 600);
    for (int i = 0; i < 600; i += 37) soup.vertices[std::size_t(3 * i + 2)] = soup.vertices[std::size_t(3 * i + 1)];
    const PlaneArea plane({5, 5, -2}, {0.2f, 0.1f, 1}, 12, 12, 20);
    BuildParams params;
    params.heuristic = Heuristic::pah;
    params.orientation = Orientation::facing;
    params.paper_splits = true;
    params.paper_probability = true;
    params.always_split = true;
    params.max_triangles_per_leaf = 1;
    params.bins = 40;
    params.width = 2;
    const TriangleBvh bvh(soup.mesh(), params, 1, &plane);
    ASSERT_EQ(bvh.triangle_count(), 600u);  // degenerate triangles included, as the original
    std::size_t ones = 0;
    for (const Node& n : bvh.bvh().nodes)
        if (n.is_leaf()) ones += n.count == 1;
    EXPECT_GT(ones, 500u);  // only triangles whose centres no plane separates share a leaf
    // Deterministic, and exact answers.
    const TriangleBvh again(soup.mesh(), params, 2, &plane);
    EXPECT_EQ(again.bvh().prim_ids, bvh.bvh().prim_ids);
    const auto rays = test::random_rays(4, 2000);
    std::vector<Hit> hits(rays.size());
    bvh.intersect(rays, Mode::closest, hits);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const Hit r = brute_force_intersect(soup.mesh(), rays[i], Mode::closest);
        ASSERT_EQ(hits[i].t, r.t) << i;
        ASSERT_EQ(hits[i].prim, r.prim) << i;
    }
}

TEST(Paper, TheRootTriesOnlyItsFirstOrientation) {
    // LSPH at threshold 0.99: the root never falls back, whatever its split's ratio.
    const auto soup = test::random_soup(2, 300);
    BuildParams params;
    params.orientation = Orientation::longest;
    params.split_plane_quality_threshold = 0.99f;
    params.paper_splits = true;
    params.always_split = true;
    params.max_triangles_per_leaf = 1;
    params.width = 2;
    struct Root final : BuildObserver {
        NodeInfo root;
        void on_node(const NodeInfo& n) override {
            if (n.depth == 0) root = n;
        }
    } watch;
    const TriangleBvh bvh(soup.mesh(), params, 1, nullptr, &watch);
    EXPECT_EQ(watch.root.orientations_tried, 1);
    EXPECT_EQ(watch.root.strategy, SplitStrategy::heuristic);
}

TEST(Paper, OctreeListsEveryPointOfTheVolumeAndSelectsByVertex) {
    const PlaneArea plane({5, 5, -1}, {0.3f, 0.1f, 1}, 4, 3, 8);
    const PointArea point({4, 6, 2}, {0.3f, -0.2f, 1}, 70, 50, 0.5f, 9);
    const InfluenceArea* areas[] = {&plane, &point};
    const PaperOctree octree(areas, 5);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-2, 12);
    int inside = 0;
    for (int i = 0; i < 20000; ++i) {
        const Vec3 p{u(rng), u(rng), u(rng)};
        const auto list = octree.lookup(p);
        for (std::uint32_t a = 0; a < 2; ++a)
            if (areas[a]->contains(p)) {
                ++inside;
                EXPECT_TRUE(std::find(list.begin(), list.end(), a) != list.end()) << i;
            }
    }
    EXPECT_GT(inside, 500);
    const auto soup = test::random_soup(5, 2000);
    const Mesh mesh = soup.mesh();
    const auto faces = octree.select(mesh, 0);
    std::size_t with_vertex_inside = 0;
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
        bool in = false;
        for (const auto v : mesh.faces[f]) in = in || plane.contains(mesh.vertices[v]);
        with_vertex_inside += in;
        if (in) {
            EXPECT_TRUE(std::binary_search(faces.begin(), faces.end(), std::uint32_t(f))) << f;
        }
    }
    EXPECT_GE(faces.size(), with_vertex_inside);
    EXPECT_LT(faces.size(), mesh.faces.size());
}
