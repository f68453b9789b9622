#include <gtest/gtest.h>

#include <cmath>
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
