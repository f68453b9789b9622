#include <gtest/gtest.h>

#include <tuple>

#include "bvhlab/reference.h"
#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

void expect_same(const Hit& got, const Hit& want, std::size_t ray) {
    EXPECT_EQ(got.prim, want.prim) << "ray " << ray;
    EXPECT_EQ(got.t, want.t) << "ray " << ray;
    EXPECT_EQ(got.u, want.u) << "ray " << ray;
    EXPECT_EQ(got.v, want.v) << "ray " << ray;
}

}  // namespace

// (seed, width)
class TraverseRandom : public ::testing::TestWithParam<std::tuple<int, int>> {};

TEST_P(TraverseRandom, EveryModeAgreesWithBruteForce) {
    const auto seed = std::uint32_t(std::get<0>(GetParam()));
    const auto soup = test::random_soup(seed, 50 + 300 * int(seed), seed % 2 ? 1.0f : 3.0f);
    const auto rays = test::random_rays(seed + 100, 2000);
    BuildParams params;
    params.max_triangles_per_leaf = 1;
    params.max_leaf_size = 1 + int(seed % 8);
    params.width = std::get<1>(GetParam());
    params.collapse.max_leaf_size = 1 + int(seed % 5);
    params.collapse.node_cost = 0.5 * seed;
    params.optimize = int(seed % 3);
    params.spatial_splits = seed % 4 != 1;
    params.reference_budget = 0.25f * float(seed % 5);
    const TriangleBvh bvh(soup.mesh(), params, 1);
    ASSERT_EQ(bvh.width(), params.width);
    std::vector<Hit> closest(rays.size()), any(rays.size()), all(rays.size());
    std::vector<std::uint32_t> counts(rays.size());
    std::vector<TraversalStats> stats(rays.size());
    bvh.intersect(rays, Mode::closest, closest);
    bvh.intersect(rays, Mode::any, any);
    bvh.intersect(rays, Mode::all, all, stats, counts);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        std::uint32_t want_count = 0;
        const Hit want = brute_force_intersect(soup.mesh(), rays[i], Mode::closest);
        (void)brute_force_intersect(soup.mesh(), rays[i], Mode::all, &want_count);
        expect_same(closest[i], want, i);
        expect_same(all[i], want, i);
        EXPECT_EQ(counts[i], want_count) << "ray " << i;
        EXPECT_EQ(any[i].found(), want.found()) << "ray " << i;
        const TraversalStats ref = brute_force_all_hits_stats(bvh, rays[i]);
        EXPECT_EQ(stats[i].box_tests, ref.box_tests) << "ray " << i;
        EXPECT_EQ(stats[i].triangle_tests, ref.triangle_tests) << "ray " << i;
        EXPECT_EQ(stats[i].interior_visits, ref.interior_visits) << "ray " << i;
        EXPECT_EQ(stats[i].leaf_visits, ref.leaf_visits) << "ray " << i;
    }
}

INSTANTIATE_TEST_SUITE_P(Seeds, TraverseRandom, ::testing::Combine(::testing::Range(1, 9), ::testing::Values(2, 4, 8)));

TEST(Traverse, ClosestCostsNoMoreThanAllHits) {
    const auto soup = test::random_soup(11, 4000);
    const auto rays = test::random_rays(12, 1000);
    const TriangleBvh bvh(soup.mesh());
    for (const Ray& r : rays) {
        TraversalStats closest, all;
        (void)bvh.intersect<Mode::closest>(r, closest);
        (void)bvh.intersect<Mode::all>(r, all);
        EXPECT_LE(closest.box_tests, all.box_tests);
        EXPECT_LE(closest.triangle_tests, all.triangle_tests);
    }
}

TEST(Traverse, ParallelBatchEqualsSingleRays) {
    const auto soup = test::random_soup(13, 5000);
    const auto rays = test::random_rays(14, 5000);
    const TriangleBvh bvh(soup.mesh());
    std::vector<Hit> hits(rays.size());
    bvh.intersect(rays, Mode::closest, hits, {}, {}, 2);
    for (std::size_t i = 0; i < rays.size(); ++i) {
        NoStats none;
        expect_same(hits[i], bvh.intersect<Mode::closest>(rays[i], none), i);
    }
}

TEST(Traverse, DegenerateTrianglesAreSkipped) {
    const std::vector<Vec3> v{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 2, 0}};
    const std::vector<Face> f{{0, 0, 1}, {0, 1, 2}, {0, 2, 2}, {0, 1, 1}};
    const TriangleBvh bvh(Mesh{v, f});
    EXPECT_EQ(bvh.triangle_count(), 1u);
    NoStats none;
    const Hit hit = bvh.intersect<Mode::closest>({{0.1f, 0.1f, 1}, 0, {0, 0, -1}, kInf}, none);
    EXPECT_EQ(hit.prim, 1);
}

TEST(Traverse, AllDegenerateMeshMissesEverything) {
    const std::vector<Vec3> v{{0, 0, 0}, {1, 0, 0}};
    const std::vector<Face> f{{0, 0, 1}};
    const TriangleBvh bvh(Mesh{v, f});
    NoStats none;
    EXPECT_FALSE(bvh.intersect<Mode::closest>({{0, 0, 1}, 0, {0, 0, -1}, kInf}, none).found());
}

TEST(Traverse, AbsurdThreadCountsAreRefused) {
    const auto soup = test::random_soup(3, 100);
    EXPECT_THROW(TriangleBvh(soup.mesh(), {}, 100000), std::invalid_argument);
    const TriangleBvh bvh(soup.mesh());
    const auto rays = test::random_rays(4, 10);
    std::vector<Hit> hits(rays.size());
    EXPECT_THROW(bvh.intersect(rays, Mode::closest, hits, {}, {}, 1 << 20), std::invalid_argument);
}

TEST(Traverse, EmptySelectionIsAnEmptyTree) {
    const auto soup = test::random_soup(3, 100);
    const std::vector<std::uint32_t> none;
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1, nullptr, nullptr, std::span<const std::uint32_t>(none));
        EXPECT_EQ(bvh.triangle_count(), 0u);
        NoStats stats;
        for (const Ray& r : test::random_rays(5, 100)) EXPECT_FALSE(bvh.intersect<Mode::closest>(r, stats).found());
    }
}

// A flat box met exactly at a negative tmin: the far distance is negative, and scaling it by
// the widening factor would move it nearer and lose the hit (found by the fuzzer).
TEST(Traverse, FlatBoxMetBehindTheOrigin) {
    const std::vector<Vec3> v{{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    const std::vector<Face> f{{0, 1, 2}, {0, 2, 3}};
    const Mesh mesh{v, f};
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(mesh, params);
        for (const float x : {0.25f, 0.5f, 0.75f}) {
            const Ray ray{{x, 0.3f, 1.0f}, -1.0f, {0, 0, 1}, kInf};  // the plane is at t = -1
            NoStats none;
            const Hit want = brute_force_intersect(mesh, ray, Mode::closest);
            ASSERT_TRUE(want.found());
            EXPECT_EQ(bvh.intersect<Mode::closest>(ray, none).t, want.t) << "width " << width;
            EXPECT_TRUE(bvh.intersect<Mode::any>(ray, none).found());
        }
    }
}

// Directions of tiny components: a box can be entered at +inf, which the scalar test counts as
// a miss; the SIMD test must too (found by the fuzzer). Subnormal components are refused: their
// reciprocals overflow.
TEST(Traverse, TinyDirectionsAgreeAcrossWidths) {
    const auto soup = test::random_soup(9, 300);
    const Ray ray{{2.9e-42f, 2.4e-38f, 3.8e-37f}, -1.0f, {7.4e-37f, 8.9e-38f, 2.9e-38f}, kInf};
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        TraversalStats stats;
        std::uint32_t count = 0;
        const Hit hit = bvh.intersect<Mode::all>(ray, stats, &count);
        const TraversalStats ref = brute_force_all_hits_stats(bvh, ray);
        EXPECT_EQ(stats.box_tests, ref.box_tests) << "width " << width;
        EXPECT_EQ(stats.triangle_tests, ref.triangle_tests) << "width " << width;
        EXPECT_EQ(hit.prim, brute_force_intersect(soup.mesh(), ray, Mode::closest).prim);
    }
    const TriangleBvh bvh(soup.mesh());
    const std::vector<Ray> subnormal{{{0, 0, 0}, 0, {1, 7.4e-40f, 0}, kInf}};
    std::vector<Hit> hits(1);
    EXPECT_THROW(bvh.intersect(subnormal, Mode::closest, hits), std::invalid_argument);
    // A component whose quotient by the largest underflows shears as zero in the triangle test
    // but not in the box test (found by the fuzzer: a hit brute force sees and the tree misses).
    const std::vector<Ray> far_apart{{{0, 0, 0}, 0, {7.1e-22f, 2.1e33f, 0}, kInf}};
    EXPECT_THROW(bvh.intersect(far_apart, Mode::closest, hits), std::invalid_argument);
    const std::vector<Ray> huge{{{0, 0, 0}, 0, {1e38f, 1, 0}, kInf}};
    EXPECT_THROW(bvh.intersect(huge, Mode::closest, hits), std::invalid_argument);
    const std::vector<Ray> fine{{{0, 0, 0}, 0, {1, 2e-38f, 0}, kInf}, {{0, 0, 0}, 0, {0x1p126f, 1, 0}, kInf}};
    std::vector<Hit> two(2);
    EXPECT_NO_THROW(bvh.intersect(fine, Mode::closest, two));
}

// Every triangle twice: each hit is a tie, which must go to the smaller index whatever the tree
// (a box whose rounded entry distance exceeds the nearest hit by rounding alone still counts).
TEST(Traverse, TiesGoToTheSmallerIndexInEveryWidth) {
    auto soup = test::random_soup(17, 400);
    const std::vector<Face> once = soup.faces;
    soup.faces.insert(soup.faces.end(), once.begin(), once.end());
    const auto rays = test::random_rays(18, 3000);
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        params.max_triangles_per_leaf = 1;
        params.max_leaf_size = 1;
        params.collapse.max_leaf_size = 1;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        for (std::size_t i = 0; i < rays.size(); ++i) {
            NoStats none;
            const Hit got = bvh.intersect<Mode::closest>(rays[i], none);
            const Hit want = brute_force_intersect(soup.mesh(), rays[i], Mode::closest);
            ASSERT_EQ(got.prim, want.prim) << "width " << width << " ray " << i;
            ASSERT_EQ(got.t, want.t);
        }
    }
}
