#include <gtest/gtest.h>

#include <random>

#include "bvhlab/area.h"

using namespace bvhlab;

TEST(Area, FastPathsAgreeWithTheClippedPolygon) {
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-1, 1), s(0.05f, 1.5f);
    const PlaneArea plane({0, 0, -5}, {0.2f, 0.1f, 1}, 6, 5, 12);
    const PointArea image({0, 0, -5}, {0.2f, 0.1f, 1}, 70, 50, 1, 14);
    const PointArea solid({0, 0, -5}, {0.2f, 0.1f, 1}, 70, 50, 1, 14, {0, 1, 0}, PointDistribution::solid_angle);
    int inside = 0;
    for (int i = 0; i < 2000; ++i) {
        const Vec3 c{3 * u(rng), 3 * u(rng), 3 * u(rng) + 1};
        const Vec3 e{s(rng), s(rng), s(rng)};
        const Aabb box{c - e, c + e};
        for (const InfluenceArea* a : {static_cast<const InfluenceArea*>(&plane), static_cast<const InfluenceArea*>(&image),
                                       static_cast<const InfluenceArea*>(&solid)}) {
            const double p = a->probability(box);
            EXPECT_NEAR(p, a->measure(a->projected_polygon(box, true)), 1e-9 * (1 + p));
            EXPECT_GE(p, 0.0);
            EXPECT_LE(p, 1.0 + 1e-12);
            inside += a->place(box) == InfluenceArea::Placement::inside;
            if (a->place(box) == InfluenceArea::Placement::outside) {
                EXPECT_EQ(p, 0.0);
            }
        }
    }
    EXPECT_GT(inside, 100);  // the fast path was exercised
}

TEST(Area, VolumeContainsItsCornersAndSelectsCrossingTriangles) {
    const PointArea area({1, 2, 3}, {0, -1, 0.5f}, 40, 30, 0.5f, 8);
    for (const DVec3& c : area.corners()) {
        const Vec3 inward{float(c.x * 0.999 + area.frame().origin.x * 0.001 + area.frame().forward.x * 0.001),
                          float(c.y * 0.999 + area.frame().origin.y * 0.001 + area.frame().forward.y * 0.001),
                          float(c.z * 0.999 + area.frame().origin.z * 0.001 + area.frame().forward.z * 0.001)};
        EXPECT_TRUE(area.contains(inward));
    }
    EXPECT_FALSE(area.contains({1, 2, 3}));  // the eye is before the near plane
    const DVec3 mid = area.frame().world({0, 0, 4});
    const Vec3 m{float(mid.x), float(mid.y), float(mid.z)};
    const DVec3 r = area.frame().right;
    const Vec3 far_r{float(r.x * 100), float(r.y * 100), float(r.z * 100)};
    // A huge triangle through the middle with every vertex outside.
    EXPECT_TRUE(area.meets({m - far_r, m + far_r, m + Vec3{0, 0, 100}}));
    EXPECT_FALSE(area.meets({{100, 100, 100}, {101, 100, 100}, {100, 101, 100}}));
}

TEST(Area, BadSettingsAreNamed) {
    EXPECT_THROW(PlaneArea({0, 0, 0}, {0, 0, 0}, 1, 1, 1), std::invalid_argument);
    EXPECT_THROW(PlaneArea({0, 0, 0}, {0, 0, 1}, 0, 1, 1), std::invalid_argument);
    EXPECT_THROW(PointArea({0, 0, 0}, {0, 0, 1}, 180, 30, 1, 2), std::invalid_argument);
    EXPECT_THROW(PointArea({0, 0, 0}, {0, 0, 1}, 30, 30, 2, 1), std::invalid_argument);
    EXPECT_THROW((void)parse_distribution("cosine"), std::invalid_argument);
}

// ray_through is window_point's inverse, and its ray is the area's: in the volume, along the
// area's direction there, its segment ending on the volume's far face.
TEST(Area, RayThroughAWindowPointIsTheAreasRay) {
    std::mt19937 rng(8);
    std::uniform_real_distribution<double> u(-1, 1);
    const PlaneArea plane({0, 0, -5}, {0.2f, 0.1f, 1}, 6, 5, 12);
    const PointArea eye({0, 0, -5}, {0.2f, 0.1f, 1}, 70, 50, 1, 14);
    for (const InfluenceArea* a : {static_cast<const InfluenceArea*>(&plane), static_cast<const InfluenceArea*>(&eye)}) {
        for (int i = 0; i < 500; ++i) {
            const Point2 w{u(rng) * a->half_width(), u(rng) * a->half_height()};
            const Ray r = a->ray_through(w);
            const Point2 back = a->window_point(r);
            EXPECT_NEAR(back.x, w.x, 1e-5 * (1 + a->half_width()));
            EXPECT_NEAR(back.y, w.y, 1e-5 * (1 + a->half_height()));
            EXPECT_TRUE(a->contains(r.org, 1e-4));
            const Vec3 end = r.org + r.dir * r.tmax;
            EXPECT_TRUE(a->contains(end, 1e-3));
            EXPECT_FALSE(a->contains(r.org + r.dir * (r.tmax * 1.01f)));  // the far face, not short of it
            EXPECT_GT(a->alignment(r), 0.99999 * length(r.dir));
            EXPECT_EQ(r.tmin, 0.0f);
        }
    }
}

TEST(Area, FirstCoveringIsTheFirstAreaThatCovers) {
    const PlaneArea plane({0, 0, -5}, {0.2f, 0.1f, 1}, 6, 5, 12);
    const PointArea point({0, 0, -5}, {0.2f, 0.1f, 1}, 70, 50, 1, 14);
    const PointArea other({4, 1, 0}, {-1, 0, 0}, 40, 30, 0.5f, 8);
    const InfluenceArea* areas[] = {&plane, &point, &other};
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<Ray> rays;
    for (int i = 0; i < 20000; ++i) {
        // Each area's own rays, and rays from anywhere in any direction.
        const InfluenceArea& a = *areas[i % 3];
        Ray r = a.ray_through({a.half_width() * u(rng), a.half_height() * u(rng)});
        if (i % 4 == 3) r = {{6 * u(rng), 6 * u(rng), 6 * u(rng)}, 0, {u(rng), u(rng), u(rng) + 0.01f}, kInf};
        rays.push_back(r);
    }
    const double cos_tolerance = std::cos(0.05), tolerance = 1e-5;
    std::vector<std::int32_t> first(rays.size());
    first_covering(areas, rays, cos_tolerance, tolerance, first, 2);
    int found[4] = {};
    for (std::size_t i = 0; i < rays.size(); ++i) {
        std::int32_t expected = -1;
        for (int a = 2; a >= 0; --a)
            if (areas[a]->covers(rays[i], length_in_double(rays[i].dir), cos_tolerance, tolerance)) expected = a;
        ASSERT_EQ(first[i], expected) << "ray " << i;
        ++found[expected + 1];
    }
    for (int k = 0; k < 4; ++k) EXPECT_GT(found[k], 100) << k;  // every answer occurs
    std::vector<std::int32_t> short_out(3);
    EXPECT_THROW(first_covering(areas, rays, cos_tolerance, tolerance, short_out), std::invalid_argument);
}
