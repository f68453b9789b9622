// Packet traversal gives every ray the answer of its single-ray traversal, to the bit.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

namespace bvhlab {
namespace {

// Coherent packets: kPacketSize rays from nearby origins (or one origin) in nearby directions.
std::vector<Ray> coherent_rays(std::uint32_t seed, int packets, bool shared_origin, bool shared_direction) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-2.0f, 12.0f), dir(-1.0f, 1.0f), jitter(-0.05f, 0.05f), len(0.0f, 20.0f);
    std::vector<Ray> rays;
    for (int p = 0; p < packets; ++p) {
        const Vec3 o{pos(rng), pos(rng), pos(rng)};
        Vec3 d{dir(rng), dir(rng), dir(rng)};
        if (p % 6 == 5) d = {0.0f, 0.0f, 1.0f};  // axis-aligned: infinite reciprocals
        const float tmin = p % 5 == 3 ? -len(rng) : 0.0f;
        const float tmax = p % 3 == 1 ? len(rng) : kInf;
        for (int lane = 0; lane < kPacketSize; ++lane) {
            Ray r{o, tmin, d, tmax};
            if (!shared_origin) r.org = o + Vec3{jitter(rng), jitter(rng), jitter(rng)};
            if (!shared_direction) r.dir = d + Vec3{jitter(rng), jitter(rng), jitter(rng)};
            // Another signature in the packet (at the end, and in the middle), an empty segment.
            if ((lane == kPacketSize - 1 || lane == kPacketSize / 2) && p % 4 == 2) r.dir = Vec3{0, 0, 0} - r.dir;
            if (lane == kPacketSize - 2 && p % 7 == 4) r.tmax = r.tmin;
            rays.push_back(r);
        }
    }
    return rays;
}

void expect_packets_match(const TriangleBvh& bvh, const std::vector<Ray>& rays, const char* what) {
    int found = 0;
    for (std::size_t base = 0; base + kPacketSize <= rays.size(); base += kPacketSize) {
        // Every lane, and a sparse set of lanes.
        constexpr unsigned all = (1u << kPacketSize) - 1;
        for (const unsigned lanes : {all, 0x5a5au & all, 0x01u, 0x8001u & all}) {
            Hit closest[kPacketSize], any[kPacketSize];
            bvh.intersect_packet<Mode::closest>(&rays[base], lanes, closest);
            bvh.intersect_packet<Mode::any>(&rays[base], lanes, any);
            for (int lane = 0; lane < kPacketSize; ++lane) {
                if (!(lanes >> lane & 1)) continue;
                NoStats none;
                const Hit want = bvh.intersect<Mode::closest>(rays[base + std::size_t(lane)], none);
                const Hit want_any = bvh.intersect<Mode::any>(rays[base + std::size_t(lane)], none);
                ASSERT_EQ(closest[lane].prim, want.prim) << what << " ray " << base + std::size_t(lane);
                ASSERT_EQ(closest[lane].t, want.t) << what << " ray " << base + std::size_t(lane);
                ASSERT_EQ(closest[lane].u, want.u);
                ASSERT_EQ(closest[lane].v, want.v);
                ASSERT_EQ(any[lane].found(), want_any.found()) << what << " ray " << base + std::size_t(lane);
                found += want.found();
            }
        }
    }
    EXPECT_GT(found, int(rays.size()) / 20) << what << ": too few hits to test anything";
}

TEST(Packet, EveryRayGetsItsSingleRayAnswer) {
    const auto soup = test::random_soup(3, 3000);
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        SCOPED_TRACE("width " + std::to_string(width));
        expect_packets_match(bvh, coherent_rays(1, 150, false, true), "shared direction");
        expect_packets_match(bvh, coherent_rays(2, 150, true, false), "shared origin");
        expect_packets_match(bvh, coherent_rays(3, 150, false, false), "neither shared");
        expect_packets_match(bvh, test::random_rays(4, 800), "random");
    }
}

// Ties: every triangle twice, so each hit must go to the smaller index in packets too.
TEST(Packet, TiesGoToTheSmallerIndex) {
    auto soup = test::random_soup(17, 400);
    const std::vector<Face> once = soup.faces;
    soup.faces.insert(soup.faces.end(), once.begin(), once.end());
    BuildParams params;
    params.width = 8;
    const TriangleBvh bvh(soup.mesh(), params, 1);
    expect_packets_match(bvh, coherent_rays(5, 200, false, true), "ties");
}

// Integer grids: edges and slab planes met exactly, origins on slab planes (0 * inf).
TEST(Packet, OriginsOnSlabPlanesAndAxisRays) {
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
        expect_packets_match(bvh, rays, "grid");
    }
}

}  // namespace
}  // namespace bvhlab

namespace bvhlab {
namespace {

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
        const auto pairs = radix_sort(keys, bits);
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

TEST(RayOrder, CoherentBatchesAnswerAsTheCallersOrder) {
    const auto soup = test::random_soup(11, 2000);
    auto rays = test::random_rays(12, 3000);
    const auto camera = coherent_rays(13, 300, true, false);
    rays.insert(rays.end(), camera.begin(), camera.end());
    const auto morton = morton_order(rays);
    std::vector<std::uint32_t> sorted = morton;
    std::sort(sorted.begin(), sorted.end());
    for (std::size_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);  // a permutation
    for (const int width : {2, 4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        for (const Mode mode : {Mode::closest, Mode::any}) {
            for (const int threads : {1, 2}) {
                std::vector<Hit> want(rays.size()), got(rays.size());
                bvh.intersect(rays, mode, want, {}, {}, threads, RayOrder::caller);
                bvh.intersect(rays, mode, got, {}, {}, threads, RayOrder::coherent);
                for (std::size_t i = 0; i < rays.size(); ++i) {
                    if (mode == Mode::any) {
                        ASSERT_EQ(got[i].found(), want[i].found()) << "ray " << i;
                        continue;
                    }
                    ASSERT_EQ(got[i].prim, want[i].prim) << "width " << width << " ray " << i;
                    ASSERT_EQ(got[i].t, want[i].t) << "ray " << i;
                    ASSERT_EQ(got[i].u, want[i].u) << "ray " << i;
                    ASSERT_EQ(got[i].v, want[i].v) << "ray " << i;
                }
            }
        }
    }
}

}  // namespace
}  // namespace bvhlab
