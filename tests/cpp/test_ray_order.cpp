// The coherent order: a stable radix sort, and batches traced in a Morton order that answer
// every ray as the caller's order does, to the bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

namespace bvhlab {
namespace {

// Groups of rays from nearby origins (or one origin) in nearby directions.
std::vector<Ray> coherent_rays(std::uint32_t seed, int groups, bool shared_origin, bool shared_direction) {
    constexpr int kGroup = 16;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-2.0f, 12.0f), dir(-1.0f, 1.0f), jitter(-0.05f, 0.05f), len(0.0f, 20.0f);
    std::vector<Ray> rays;
    for (int g = 0; g < groups; ++g) {
        const Vec3 o{pos(rng), pos(rng), pos(rng)};
        Vec3 d{dir(rng), dir(rng), dir(rng)};
        if (g % 6 == 5) d = {0.0f, 0.0f, 1.0f};  // axis-aligned: infinite reciprocals
        const float tmin = g % 5 == 3 ? -len(rng) : 0.0f;
        const float tmax = g % 3 == 1 ? len(rng) : kInf;
        for (int k = 0; k < kGroup; ++k) {
            Ray r{o, tmin, d, tmax};
            if (!shared_origin) r.org = o + Vec3{jitter(rng), jitter(rng), jitter(rng)};
            if (!shared_direction) r.dir = d + Vec3{jitter(rng), jitter(rng), jitter(rng)};
            // Another direction in the group (at the end, and in the middle), an empty segment.
            if ((k == kGroup - 1 || k == kGroup / 2) && g % 4 == 2) r.dir = Vec3{0, 0, 0} - r.dir;
            if (k == kGroup - 2 && g % 7 == 4) r.tmax = r.tmin;
            rays.push_back(r);
        }
    }
    return rays;
}

void expect_coherent_matches(const TriangleBvh& bvh, const std::vector<Ray>& rays, const std::string& what) {
    for (const Mode mode : {Mode::closest, Mode::any}) {
        for (const int threads : {1, 2}) {
            std::vector<Hit> want(rays.size()), got(rays.size());
            bvh.intersect(rays, mode, want, {}, {}, threads, RayOrder::caller);
            bvh.intersect(rays, mode, got, {}, {}, threads, RayOrder::coherent);
            int found = 0;
            for (std::size_t i = 0; i < rays.size(); ++i) {
                found += want[i].found();
                if (mode == Mode::any) {
                    ASSERT_EQ(got[i].found(), want[i].found()) << what << " ray " << i;
                    continue;
                }
                ASSERT_EQ(got[i].prim, want[i].prim) << what << " ray " << i;
                ASSERT_EQ(got[i].t, want[i].t) << what << " ray " << i;
                ASSERT_EQ(got[i].u, want[i].u) << what << " ray " << i;
                ASSERT_EQ(got[i].v, want[i].v) << what << " ray " << i;
            }
            EXPECT_GT(found, int(rays.size()) / 20) << what << ": too few hits to test anything";
        }
    }
}

TEST(RayOrder, RadixOrderIsAStableSort) {
    std::mt19937 rng(9);
    // Every split into digits: one pass, passes of even and uneven digits, and all 32 bits.
    for (const int bits : {0, 1, 8, 11, 12, 17, 22, 23, 32}) {
        std::vector<std::uint32_t> keys(200000);  // several chunks
        // Few distinct keys, so that ties are common.
        const std::uint64_t range = std::min<std::uint64_t>(std::uint64_t(1) << bits, 70000);
        const std::uint32_t high = bits >= 20 ? std::uint32_t((std::uint64_t(1) << bits) - range) : 0;
        for (auto& k : keys) k = high + std::uint32_t(rng() % range);
        const auto order = radix_order(keys, bits);
        std::vector<std::uint64_t> pairs(keys.size());
        for (std::size_t i = 0; i < keys.size(); ++i) pairs[i] = std::uint64_t(keys[i]) << 32 | i;
        radix_sort(pairs, bits);
        ASSERT_EQ(order.size(), keys.size());
        for (std::size_t i = 0; i < order.size(); ++i) {
            ASSERT_EQ(pairs[i], std::uint64_t(keys[order[i]]) << 32 | order[i]) << bits << " bits";
            if (i == 0) continue;
            ASSERT_LE(keys[order[i - 1]], keys[order[i]]) << bits << " bits";
            if (keys[order[i - 1]] == keys[order[i]]) {
                ASSERT_LT(order[i - 1], order[i]) << bits << " bits";
            }
        }
    }
}

TEST(RayOrder, MortonOrderIsAPermutation) {
    auto rays = test::random_rays(12, 3000);
    const auto camera = coherent_rays(13, 300, true, false);
    rays.insert(rays.end(), camera.begin(), camera.end());
    std::vector<std::uint32_t> sorted = morton_order(rays);
    std::sort(sorted.begin(), sorted.end());
    ASSERT_EQ(sorted.size(), rays.size());
    for (std::size_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);
}

TEST(RayOrder, CoherentBatchesAnswerAsTheCallersOrder) {
    const auto soup = test::random_soup(3, 3000);
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        SCOPED_TRACE("width " + std::to_string(width));
        expect_coherent_matches(bvh, coherent_rays(1, 150, false, true), "shared direction");
        expect_coherent_matches(bvh, coherent_rays(2, 150, true, false), "shared origin");
        expect_coherent_matches(bvh, coherent_rays(3, 150, false, false), "neither shared");
        expect_coherent_matches(bvh, test::random_rays(4, 800), "random");
    }
}

// Ties: every triangle twice, so each hit must go to the smaller index in either order.
TEST(RayOrder, TiesGoToTheSmallerIndex) {
    auto soup = test::random_soup(17, 400);
    const std::vector<Face> once = soup.faces;
    soup.faces.insert(soup.faces.end(), once.begin(), once.end());
    BuildParams params;
    params.width = 8;
    const TriangleBvh bvh(soup.mesh(), params, 1);
    expect_coherent_matches(bvh, coherent_rays(5, 200, false, true), "ties");
}

// Integer grids: edges and slab planes met exactly, origins on slab planes (0 * inf).
TEST(RayOrder, OriginsOnSlabPlanesAndAxisRays) {
    test::Soup soup;
    for (int x = 0; x < 6; ++x)
        for (int y = 0; y < 6; ++y) {
            const auto base = std::uint32_t(soup.vertices.size());
            const auto fx = float(x), fy = float(y), fz = float((x + y) % 3);
            soup.vertices.insert(soup.vertices.end(), {{fx, fy, fz}, {fx + 1, fy, fz}, {fx, fy + 1, fz}});
            soup.faces.push_back({base, base + 1, base + 2});
        }
    std::vector<Ray> rays;
    for (int i = 0; i < 8 * 40; ++i) {
        const auto a = float(i % 7), b = float(i / 7 % 7);
        rays.push_back({{a, b, -1}, i % 3 == 0 ? -2.0f : 0.0f, {0, 0, 1}, kInf});
        if (i % 2) rays.back().dir = {0.0f, i % 4 == 1 ? 0.0f : 0.25f, 1.0f};
    }
    for (const int width : {4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        expect_coherent_matches(bvh, rays, "grid");
    }
}

}  // namespace
}  // namespace bvhlab
