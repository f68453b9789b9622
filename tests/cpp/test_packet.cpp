// Packets of rays (TriangleBvh::intersect_run and the batch call, ray_packet.h) answer every ray
// as it is answered alone, to the bit, and as brute force does.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "bvhlab/reference.h"
#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

namespace bvhlab {
namespace {

// Runs of rays of one direction (a plane wave over part of the scene), of `run` rays each:
// origins on a grid of `spacing`, some segments bounded or starting later, some rays of
// another direction or from behind their origin breaking the runs.
std::vector<Ray> plane_waves(std::uint32_t seed, int runs, int run, float spacing, bool axis_aligned) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-2.0f, 12.0f), dir(-1.0f, 1.0f), len(0.0f, 20.0f);
    std::vector<Ray> rays;
    for (int g = 0; g < runs; ++g) {
        Vec3 d{dir(rng), dir(rng), dir(rng)};
        if (axis_aligned) d = {0.0f, 0.0f, g % 2 ? -1.0f : 1.0f};
        const Vec3 o{pos(rng), pos(rng), axis_aligned ? (g % 2 ? 12.0f : -2.0f) : pos(rng)};
        for (int k = 0; k < run; ++k) {
            const auto u = float(k % 4), v = float(k / 4);
            Ray r{axis_aligned ? Vec3{std::floor(o.x) + u, std::floor(o.y) + v, o.z}  // on slab planes
                               : o + Vec3{u * spacing, v * spacing, (u - v) * spacing},
                  0.0f, d, kInf};
            if (k % 3 == 1) r.tmax = len(rng);
            if (k % 5 == 2) r.tmin = len(rng) * 0.25f;
            if (r.tmax < r.tmin) std::swap(r.tmin, r.tmax);
            if (k % 11 == 7) r.tmax = r.tmin;  // an empty segment
            if (g % 4 == 3 && k == run / 2) r.tmin = -1.0f;                   // from behind: alone
            if (g % 5 == 4 && k == run / 3) r.dir = Vec3{0, 0, 0} - r.dir;   // another direction
            rays.push_back(r);
        }
    }
    return rays;
}

void expect_packets_match(const TriangleBvh& bvh, const Mesh& mesh, const std::vector<Ray>& rays,
                          const std::string& what, bool brute_force = false) {
    for (const Mode mode : {Mode::closest, Mode::any}) {
        // Runs as packets, and the batch call in the caller's order (whose neighbours of one
        // direction go as packets too).
        std::vector<Hit> run(rays.size()), batch(rays.size());
        if (mode == Mode::closest) bvh.intersect_run<Mode::closest>(rays, run.data());
        else bvh.intersect_run<Mode::any>(rays, run.data());
        bvh.intersect(rays, mode, batch, {}, {}, 1, RayOrder::caller);
        int found = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            NoStats none;
            const Hit want = mode == Mode::closest ? bvh.intersect<Mode::closest>(rays[i], none)
                                                   : bvh.intersect<Mode::any>(rays[i], none);
            found += want.found();
            for (const Hit& got : {run[i], batch[i]}) {
                ASSERT_EQ(got.found(), want.found()) << what << " ray " << i;
                if (mode == Mode::any) continue;
                ASSERT_EQ(got.prim, want.prim) << what << " ray " << i;
                ASSERT_EQ(got.t, want.t) << what << " ray " << i;
                ASSERT_EQ(got.u, want.u) << what << " ray " << i;
                ASSERT_EQ(got.v, want.v) << what << " ray " << i;
            }
            if (mode == Mode::closest && brute_force) {
                const Hit ref = brute_force_intersect(mesh, rays[i], Mode::closest);
                ASSERT_EQ(run[i].prim, ref.prim) << what << " ray " << i;
                ASSERT_EQ(run[i].t, ref.t) << what << " ray " << i;
            }
        }
        EXPECT_GT(found, int(rays.size()) / 20) << what << ": too few hits to test anything";
    }
}

TEST(Packets, AnswerAsSingleRaysAndBruteForce) {
    // Small and large triangles: packets that split early, and packets that stay whole.
    for (const float size : {0.6f, 3.0f}) {
        const auto soup = test::random_soup(5, size < 1 ? 8000 : 2000, size);
        for (const int width : {2, 4, 8}) {
            BuildParams params;
            params.width = width;
            const TriangleBvh bvh(soup.mesh(), params, 1);
            const std::string what = "size " + std::to_string(size) + ", width " + std::to_string(width);
            // Runs of every length from 1 to past a packet, dense and spread origins.
            for (const int run : {1, 2, 3, 7, 8, 9, 16, 24}) {
                const auto rays = plane_waves(std::uint32_t(run), 400 / run + 20, run, 0.01f, false);
                expect_packets_match(bvh, soup.mesh(), rays, what + ", run " + std::to_string(run), run == 16);
            }
            // Origins too far apart for a packet (packet_spread), and some just close enough.
            expect_packets_match(bvh, soup.mesh(), plane_waves(31, 40, 16, 0.5f, false), what + ", spread");
            expect_packets_match(bvh, soup.mesh(), plane_waves(33, 40, 16, 0.1f, false), what + ", near the spread");
            expect_packets_match(bvh, soup.mesh(), test::random_rays(32, 600), what + ", random");
        }
    }
}

// intersect_packet takes any rays: those that cannot be one packet go one by one.
TEST(Packets, RaysThatAreNoPacketGoAlone) {
    const auto soup = test::random_soup(8, 3000, 1.0f);
    BuildParams params;
    params.width = 8;
    const TriangleBvh bvh(soup.mesh(), params, 1);
    const auto random = test::random_rays(9, 400);
    const auto waves = plane_waves(10, 40, 8, 0.01f, false);
    int hits = 0;
    for (std::size_t first = 0; first + 8 <= 400; first += 8) {
        for (const auto* rays : {&random, &waves}) {
            const std::span<const Ray> some(rays->data() + first, 8);
            Hit got[8];
            bvh.intersect_packet<Mode::closest>(some, got);
            for (std::size_t i = 0; i < some.size(); ++i) {
                NoStats none;
                const Hit want = bvh.intersect<Mode::closest>(some[i], none);
                hits += want.found();
                ASSERT_EQ(got[i].prim, want.prim) << "ray " << first + i;
                ASSERT_EQ(got[i].t, want.t) << "ray " << first + i;
            }
        }
    }
    EXPECT_GT(hits, 40);
}

// Every triangle twice: each hit goes to the smaller index, whichever lane finds it first.
TEST(Packets, TiesGoToTheSmallerIndex) {
    auto soup = test::random_soup(17, 500, 2.0f);
    const std::vector<Face> once = soup.faces;
    soup.faces.insert(soup.faces.end(), once.begin(), once.end());
    BuildParams params;
    params.width = 8;
    const TriangleBvh bvh(soup.mesh(), params, 1);
    expect_packets_match(bvh, soup.mesh(), plane_waves(6, 60, 8, 0.02f, false), "ties", true);
}

// Axis-aligned directions (infinite reciprocals: the packet's interval test meets 0 * inf) from
// origins on the slab planes of an integer grid, whose edges the rays meet exactly.
TEST(Packets, AxisRaysFromSlabPlanes) {
    test::Soup soup;
    for (int x = 0; x < 10; ++x)
        for (int y = 0; y < 10; ++y) {
            const auto base = std::uint32_t(soup.vertices.size());
            const auto fx = float(x), fy = float(y), fz = float((x + y) % 4);
            soup.vertices.insert(soup.vertices.end(),
                                 {{fx, fy, fz}, {fx + 1, fy, fz}, {fx, fy + 1, fz}, {fx + 1, fy + 1, fz + 1}});
            soup.faces.push_back({base, base + 1, base + 2});
            soup.faces.push_back({base + 1, base + 3, base + 2});
        }
    for (const int width : {4, 8}) {
        BuildParams params;
        params.width = width;
        const TriangleBvh bvh(soup.mesh(), params, 1);
        expect_packets_match(bvh, soup.mesh(), plane_waves(7, 60, 8, 1.0f, true), "grid", true);
    }
}

}  // namespace
}  // namespace bvhlab
