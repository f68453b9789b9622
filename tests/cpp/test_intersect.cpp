#include <gtest/gtest.h>

#include <random>

#include "bvhlab/intersect.h"
#include "bvhlab/triangle_packet.h"

using namespace bvhlab;

namespace {

bool hits(const Triangle& tri, const Ray& ray, float* t_out = nullptr) {
    float t, u, v;
    const bool hit = TriangleRay(ray).intersect(tri, ray.tmin, ray.tmax, t, u, v);
    if (hit && t_out) *t_out = t;
    return hit;
}

}  // namespace

TEST(Triangle, HitReportsDistanceAndBarycentrics) {
    const Triangle tri{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    const Ray ray{{0.25f, 0.5f, 3.0f}, 0.0f, {0, 0, -2}, kInf};
    float t, u, v;
    ASSERT_TRUE(TriangleRay(ray).intersect(tri, 0.0f, kInf, t, u, v));
    EXPECT_FLOAT_EQ(t, 1.5f);
    EXPECT_FLOAT_EQ(u, 0.25f);
    EXPECT_FLOAT_EQ(v, 0.5f);
}

TEST(Triangle, SegmentLimitsAreHonoured) {
    const Triangle tri{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    EXPECT_FALSE(hits(tri, {{0.2f, 0.2f, 1.0f}, 0.0f, {0, 0, -1}, 0.5f}));
    EXPECT_FALSE(hits(tri, {{0.2f, 0.2f, 1.0f}, 1.5f, {0, 0, -1}, kInf}));
    EXPECT_TRUE(hits(tri, {{0.2f, 0.2f, 1.0f}, 1.0f, {0, 0, -1}, 1.0f}));
    EXPECT_FALSE(hits(tri, {{0.2f, 0.2f, 1.0f}, 0.0f, {0, 0, 1}, kInf}));  // behind
}

TEST(Triangle, SharedEdgeAndVertexAreWatertight) {
    // Two triangles sharing the diagonal of the unit square: rays through the diagonal must hit
    // at least one of them (the square's own corners are the mesh boundary, and an oblique
    // ray's rounded origin may pass just outside them).
    const Triangle a{{0, 0, 0}, {1, 0, 0}, {1, 1, 0}}, b{{0, 0, 0}, {1, 1, 0}, {0, 1, 0}};
    for (int i = 1; i < 64; ++i) {
        const float s = float(i) / 64.0f;
        for (const Vec3 dir : {Vec3{0, 0, -1}, Vec3{0.3f, -0.2f, -1}, Vec3{-0.7f, 0.1f, -0.4f}}) {
            const Vec3 target{s, s, 0};
            const Ray ray{target - dir * 3.0f, 0.0f, dir, kInf};
            EXPECT_TRUE(hits(a, ray) || hits(b, ray)) << "s = " << s;
        }
    }
}

TEST(Triangle, DegenerateNeverHits) {
    const Triangle dup{{0, 0, 0}, {0, 0, 0}, {1, 1, 0}}, line{{0, 0, 0}, {1, 1, 0}, {2, 2, 0}};
    EXPECT_TRUE(dup.degenerate());
    EXPECT_TRUE(line.degenerate());
    EXPECT_FALSE(Triangle({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}).degenerate());
    for (const Vec3 o : {Vec3{0.5f, 0.5f, 1}, Vec3{0, 0, 1}, Vec3{1, 1, 1}})
        EXPECT_FALSE(hits(dup, {o, 0.0f, {0, 0, -1}, kInf}));
}

// A sliver 9.3e9 long, seen from a point near it along a tiny direction: the float distance was
// 1.4e28 (a point 1.5e7 outside the triangle's box, so a tree culled what brute force hit), while
// the line crosses the plane behind the origin (found by tests/fuzz/fuzz_trace.cpp).
TEST(Triangle, HitsStayInsideTheTrianglesBox) {
    const Triangle tri{{9.26845235e9f, 1.52706361f, -1.64918363f}, {1.53140473f, 2.06592171e-38f, -3056.0f},
                       {3.97270209e-34f, 2.2775203e-38f, 2.125f}};
    const float d = -1.03637e-21f;
    Ray ray{{865310080.0f, d, d}, 0.0f, {d, d, d}, kInf};
    EXPECT_FALSE(hits(tri, ray));
    ray.tmin = -kInf;  // the crossing behind the origin, settled in double
    float t = 0;
    ASSERT_TRUE(hits(tri, ray, &t));
    EXPECT_LT(t, 0.0f);
    const Aabb box = tri.bounds();
    for (int k = 0; k < 3; ++k) {
        const double at = double(ray.org[k]) + double(t) * ray.dir[k];
        EXPECT_GE(at, box.lo[k] - 1e-3 * (box.hi[k] - box.lo[k]));
        EXPECT_LE(at, box.hi[k] + 1e-3 * (box.hi[k] - box.lo[k]));
    }
}

TEST(Box, SlabTestWithZeroDirectionComponents) {
    const float box[8] = {0, 0, 0, 0, 1, 1, 1, 0};
    const BoxRay inside(Ray{{0.5f, 0.5f, -1}, 0.0f, {0, 0, 1}, kInf});
    EXPECT_FLOAT_EQ(inside.enter(box, 0.0f, kInf), 1.0f);
    const BoxRay outside(Ray{{1.5f, 0.5f, -1}, 0.0f, {0, 0, 1}, kInf});
    EXPECT_EQ(outside.enter(box, 0.0f, kInf), kInf);
    // Origin exactly on a face plane, moving within it: 0 * inf must not lose the box.
    const BoxRay on_face(Ray{{1.0f, 0.5f, -1}, 0.0f, {0, 0, 1}, kInf});
    EXPECT_FLOAT_EQ(on_face.enter(box, 0.0f, kInf), 1.0f);
    const BoxRay on_edge(Ray{{0.0f, 1.0f, -1}, 0.0f, {0, 0, -1}, kInf});
    EXPECT_EQ(on_edge.enter(box, 0.0f, kInf), kInf);  // moving away
}

TEST(Box, SegmentAndInsideOrigin) {
    const float box[8] = {0, 0, 0, 0, 1, 1, 1, 0};
    const BoxRay r(Ray{{0.5f, 0.5f, 0.5f}, 0.0f, {1, 1, 1}, kInf});
    EXPECT_FLOAT_EQ(r.enter(box, 0.0f, kInf), 0.0f);
    const BoxRay far(Ray{{-3, 0.5f, 0.5f}, 0.0f, {1, 0, 0}, kInf});
    EXPECT_EQ(far.enter(box, 0.0f, 2.0f), kInf);
    EXPECT_FLOAT_EQ(far.enter(box, 0.0f, 3.0f), 3.0f);  // the segment just touches the face
}

// The packet test answers each lane as the scalar test does, bit for bit, or hands the lane
// to it: on integer grids, where edge functions are exactly zero again and again, and on
// random triangles.
TEST(TrianglePacket, LanesAnswerAsTheScalarTest) {
    std::mt19937 rng(7);
    std::uniform_int_distribution<int> grid(-2, 2);
    std::uniform_real_distribution<float> real(-2.0f, 2.0f);
    int hits = 0, scalar_lanes = 0;
    for (int round = 0; round < 4000; ++round) {
        const bool on_grid = round % 2 == 0;
        auto coord = [&] { return on_grid ? float(grid(rng)) : real(rng); };
        TrianglePacket p{};
        Triangle tris[4];
        const int used = 1 + round % 4;
        for (int lane = 0; lane < 4; ++lane) {
            tris[lane] = {{coord(), coord(), coord()}, {coord(), coord(), coord()}, {coord(), coord(), coord()}};
            const Vec3 v[3] = {tris[lane].v0, tris[lane].v1, tris[lane].v2};
            for (int i = 0; i < 3; ++i)
                for (int a = 0; a < 3; ++a) p.v[i][a][lane] = v[i][a];
            p.prim[lane] = lane < used ? lane : -1;
        }
        Ray ray{{coord(), coord(), coord() + 5}, 0.0f, {coord(), coord(), -1.0f - float(round % 3)}, kInf};
        if (round % 5 == 0) ray.dir = {0, 0, -1};
        if (round % 7 == 0) ray.tmax = 5.0f;
        const TriangleRay scalar(ray);
        const PacketRay::Result r = PacketRay(scalar).intersect(p, scalar, ray.tmin, ray.tmax);
        EXPECT_EQ(r.hits & r.scalar, 0u);
        for (int lane = 0; lane < 4; ++lane) {
            float t, u, v;
            const bool hit = scalar.intersect(tris[lane], ray.tmin, ray.tmax, t, u, v);
            if (lane >= used) {
                EXPECT_FALSE((r.hits | r.scalar) >> lane & 1u) << "unused lane " << lane;
                continue;
            }
            hits += hit;
            scalar_lanes += r.scalar >> lane & 1u;
            if (r.scalar >> lane & 1u) continue;  // the scalar test decides
            ASSERT_EQ(bool(r.hits >> lane & 1u), hit) << "round " << round << " lane " << lane;
            if (hit) {
                EXPECT_EQ(r.t[lane], t);
                EXPECT_EQ(r.u[lane], u);
                EXPECT_EQ(r.v[lane], v);
            }
        }
    }
    EXPECT_GT(hits, 100);
    EXPECT_GT(scalar_lanes, 10);  // the grids do reach the double path
}
