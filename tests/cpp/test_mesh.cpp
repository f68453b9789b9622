#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <string>

#include "bvhlab/mesh.h"
#include "bvhlab/triangle_bvh.h"

using namespace bvhlab;

namespace {

std::string error_of(auto&& fn) {
    try {
        fn();
    } catch (const std::invalid_argument& e) {
        return e.what();
    }
    return "";
}

}  // namespace

TEST(Mesh, ProblemsAreNamed) {
    std::vector<Vec3> v{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    std::vector<Face> f{{0, 1, 2}};
    EXPECT_EQ(error_of([&] { Mesh{v, f}.validate(); }), "");
    EXPECT_NE(error_of([&] { Mesh{v, {}}.validate(); }).find("no faces"), std::string::npos);
    v[1].y = std::nanf("");
    EXPECT_NE(error_of([&] { Mesh{v, f}.validate(); }).find("vertex 1"), std::string::npos);
    v[1].y = INFINITY;
    EXPECT_NE(error_of([&] { TriangleBvh{Mesh{v, f}}; }).find("vertex 1"), std::string::npos);
    v[1].y = 0;
    f[0][2] = 7;
    const std::string e = error_of([&] { Mesh{v, f}.validate(); });
    EXPECT_NE(e.find("face 0"), std::string::npos);
    EXPECT_NE(e.find("7"), std::string::npos);
}

TEST(Rays, ProblemsAreNamed) {
    std::vector<Ray> rays(3, Ray{{0, 0, 0}, 0, {0, 0, 1}, kInf});
    EXPECT_EQ(error_of([&] { validate_rays(rays); }), "");
    rays[2].dir = {0, 0, 0};
    EXPECT_NE(error_of([&] { validate_rays(rays); }).find("ray 2: direction is zero"), std::string::npos);
    rays[2].dir = {0, 0, 1};
    rays[1].tmin = 5;
    rays[1].tmax = 1;
    EXPECT_NE(error_of([&] { validate_rays(rays); }).find("ray 1: tmin"), std::string::npos);
    rays[1].tmin = 0;
    rays[0].org.x = std::nanf("");
    EXPECT_NE(error_of([&] { validate_rays(rays); }).find("ray 0: origin ox"), std::string::npos);
}

// valid_ray (vector code) against the rules of mesh.h written out one component at a time,
// on rays built from the values where the rules change: zeros of both signs, subnormals, the
// smallest normal float, 2^-126 of the largest component and just below, 2^126, the largest
// float, infinities and NaN.
TEST(Rays, ValidRayFollowsTheRules) {
    const float specials[] = {0.0f, -0.0f, 1.0f, -2.5f, 1e-40f, -1e-40f, std::numeric_limits<float>::min(),
                              0x1p-126f * 3.0f, 0x1p-127f * 3.0f, 0x1p126f, 0x1p127f,
                              std::numeric_limits<float>::max(), kInf, -kInf, std::nanf(""), 3e38f, 1e-30f};
    const auto rule = [](const Ray& r) {
        const float largest = std::max({std::fabs(r.dir.x), std::fabs(r.dir.y), std::fabs(r.dir.z)});
        bool ok = largest > 0 && largest <= kMaxDirection && std::isfinite(r.tmin) && r.tmin <= r.tmax;
        for (int k = 0; k < 3; ++k) {
            const float d = std::fabs(r.dir[k]);
            ok = ok && std::isfinite(r.org[k]);
            ok = ok && (d == 0.0f || (d >= std::numeric_limits<float>::min() && d * 0x1p126f >= largest));
        }
        return ok;
    };
    std::mt19937 rng(5);
    std::uniform_int_distribution<std::size_t> pick(0, std::size(specials) - 1);
    std::uniform_int_distribution<int> coin(0, 2);
    int valid = 0;
    for (int i = 0; i < 200000; ++i) {
        float v[8];
        for (float& x : v) x = coin(rng) == 0 ? specials[pick(rng)] : float(coin(rng)) - 0.75f;
        Ray r;
        std::memcpy(&r, v, sizeof r);
        ASSERT_EQ(valid_ray(r), rule(r)) << "ray " << i;
        valid += rule(r);
    }
    EXPECT_GT(valid, 1000);  // both answers are exercised
}
