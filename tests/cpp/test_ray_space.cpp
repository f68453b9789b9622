// Ray-space trees and grids: an own ray's answer through a tree boxed in its area's ray space, or
// through a grid over it, is the world tree's, to the bit, and brute force's; a scene with
// ray-space structures answers as one without.
#include <gtest/gtest.h>

#include <random>
#include <string>

#include "bvhlab/ray_space.h"
#include "bvhlab/reference.h"
#include "bvhlab/scene.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

double tolerance_of(const Aabb& b) {
    double largest = 0;
    for (int k = 0; k < 3; ++k) largest = std::max({largest, std::fabs(double(b.lo[k])), std::fabs(double(b.hi[k]))});
    return Scene::kTolerance * (double(length(b.extent())) + largest);
}

// The area's rays through random window points, cut as sample_rays cuts them, then varied:
// segments from behind the origin, to infinity, short ones; a point area's also from its eye.
std::vector<Ray> own_rays(const InfluenceArea& area, std::uint32_t seed, int count) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Ray> rays;
    const bool point = dynamic_cast<const PointArea*>(&area) != nullptr;
    for (int i = 0; i < count; ++i) {
        Ray r = area.ray_through({u(rng) * area.half_width(), u(rng) * area.half_height()});
        switch (i % 5) {
            case 1: r.tmax = kInf; break;
            case 2: r.tmin = -2.0f; break;
            case 3: r.tmax *= 0.3f; break;
            case 4:
                if (point) {  // from the eye, through the same window point
                    const DVec3& e = area.frame().origin;
                    r.org = {float(e.x), float(e.y), float(e.z)};
                    r.tmax = kInf;
                }
                break;
            default: break;
        }
        rays.push_back(r);
    }
    return rays;
}

// A world tree over the mesh, the area's ray space for it, and the triangles the tree holds.
struct Trees {
    TriangleBvh world;
    std::optional<RaySpace> space;
    std::vector<Triangle> triangles;
    std::vector<std::uint32_t> faces;
    Trees(const Mesh& mesh, const InfluenceArea& area) : world(mesh, BuildParams{}, 2) {
        const Aabb bounds = world.bvh().nodes[0].bounds();
        space = RaySpace::of(area, bounds, tolerance_of(bounds));
        world.held_triangles(triangles, faces);
    }
};

void expect_same(const Hit& got, const Hit& want, const std::string& what) {
    ASSERT_EQ(got.prim, want.prim) << what;
    ASSERT_EQ(got.t, want.t) << what;
    ASSERT_EQ(got.u, want.u) << what;
    ASSERT_EQ(got.v, want.v) << what;
}

// Every own ray of `area` through a ray-space tree of the whole mesh against the world tree
// (closest: to the bit; any: hit or miss) and brute force.
void check_area(const Mesh& mesh, const InfluenceArea& area, const std::string& name, int count = 3000) {
    const Trees trees(mesh, area);
    const TriangleBvh& world = trees.world;
    const std::optional<RaySpace>& space = trees.space;
    ASSERT_TRUE(space.has_value());
    // Trees of width 4 and 8, and a grid (width 0 here).
    for (const int width : {4, 8, 0}) {
        BuildParams params;
        params.width = width == 0 ? 8 : width;
        const SpaceBvh tree(*space, trees.triangles, trees.faces, params, 2,
                            width == 0 ? SpaceLayout::grid : SpaceLayout::tree);
        // A grid of many cells, but round an eye inside the soup: triangles beside and behind it
        // have no bounded image and fill every cell, so there the grid stays coarse.
        if (width == 0 && name != "point inside") {
            EXPECT_GT(tree.cells_x() * tree.cells_y(), 100) << name;
        }
        int own = 0, found = 0;
        const std::vector<Ray> rays = own_rays(area, 17, count);
        for (std::size_t i = 0; i < rays.size(); ++i) {
            const std::string what = name + " width " + std::to_string(width) + " ray " + std::to_string(i);
            SpaceRay s;
            if (!space->own(rays[i], s)) continue;
            ++own;
            NoStats none;
            const Hit want = world.intersect<Mode::closest>(rays[i], none);
            expect_same(tree.intersect<Mode::closest>(rays[i], s, none), want, what);
            ASSERT_EQ(tree.intersect<Mode::any>(rays[i], s, none).found(), want.found()) << what;
            const Hit brute = brute_force_intersect(mesh, rays[i], Mode::closest);
            ASSERT_EQ(want.prim, brute.prim) << what;
            ASSERT_EQ(want.t, brute.t) << what;
            found += want.found();
        }
        EXPECT_GT(own, count * 9 / 10) << name << ": most of the area's rays are its own";
        EXPECT_GT(found, own / 10) << name << ": too few hits to test anything";
    }
}

}  // namespace

TEST(RaySpace, OwnRaysAnswerAsTheWorldTreeAndBruteForce) {
    const auto soup = test::random_soup(41, 3000);
    const Mesh mesh = soup.mesh();
    // Plane areas: oblique, and along an axis (zero direction components); point areas: an eye
    // outside the soup, and one inside it (triangles around, beside and behind the eye).
    check_area(mesh, PlaneArea({5, 5, -1}, {0.1f, 0.2f, 1}, 8, 7, 14), "oblique plane");
    check_area(mesh, PlaneArea({5, 5, 12}, {0, 0, -1}, 9, 9, 14), "axis plane");
    check_area(mesh, PointArea({4, 6, -3}, {0.3f, -0.2f, 1}, 70, 50, 0.5f, 18), "point outside");
    check_area(mesh, PointArea({5, 5, 5}, {-0.4f, 0.1f, 0.6f}, 100, 80, 0.05f, 12), "point inside");
}

TEST(RaySpace, RaysAlongSharedEdgesAndVerticesFindOneOfTheirTriangles) {
    // An integer grid of triangles, two a cell, crossed by a plane area's rays through its
    // vertices and edges exactly, and by a point area's rays from an eye over it.
    std::vector<Vec3> vertices;
    std::vector<Face> faces;
    const int n = 24;
    for (int y = 0; y <= n; ++y)
        for (int x = 0; x <= n; ++x) vertices.push_back({float(x), float(y), float((x * 7 + y * 3) % 5) * 0.25f});
    for (int y = 0; y < n; ++y)
        for (int x = 0; x < n; ++x) {
            const auto a = std::uint32_t(y * (n + 1) + x), b = a + 1, c = a + std::uint32_t(n + 1), d = c + 1;
            faces.push_back({a, b, d});
            faces.push_back({a, d, c});
        }
    const Mesh mesh{vertices, faces};
    const PlaneArea plane({12, 12, 5}, {0, 0, -1}, 20, 20, 10);
    const Trees trees(mesh, plane);
    const TriangleBvh& world = trees.world;
    const std::optional<RaySpace>& space = trees.space;
    ASSERT_TRUE(space.has_value());
    for (const SpaceLayout layout : {SpaceLayout::tree, SpaceLayout::grid}) {
        const SpaceBvh tree(*space, trees.triangles, trees.faces, BuildParams{}, 2, layout);
        int hits = 0;
        for (int y = 4; y <= 20; ++y)
            for (int x = 4; x <= 20; ++x)
                for (const float dx : {0.0f, 0.5f}) {  // a vertex, or the middle of an edge
                    const Ray ray{{float(x) + dx, float(y), 5}, 0.0f, plane.direction_at({}), 10};
                    SpaceRay s;
                    ASSERT_TRUE(space->own(ray, s));
                    NoStats none;
                    const Hit want = world.intersect<Mode::closest>(ray, none);
                    expect_same(tree.intersect<Mode::closest>(ray, s, none), want,
                                std::string(kSpaceLayoutNames[std::size_t(layout)]) + " ray " + std::to_string(x));
                    hits += want.found();
                }
        EXPECT_EQ(hits, 17 * 17 * 2) << "a ray through a shared vertex or edge hits one of its triangles";
    }
}

TEST(RaySpace, AScenesAnswersAreTheSameWithAndWithoutRaySpaceTrees) {
    const auto soup = test::random_soup(43, 4000);
    const PlaneArea plane({5, 5, -1}, {0.1f, 0.2f, 1}, 6, 5, 12);
    const PointArea point({4, 6, 2}, {0.3f, -0.2f, 1}, 70, 50, 0.5f, 9);
    const InfluenceArea* areas[] = {&plane, &point};
    // Each area's own rays, the same tilted a little (affine but not own), and random rays.
    std::vector<Ray> rays = test::random_rays(9, 2000);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> tilt(-0.02f, 0.02f);
    for (const InfluenceArea* area : areas)
        for (Ray r : own_rays(*area, 23, 3000)) {
            rays.push_back(r);
            r.dir = {r.dir.x + tilt(rng), r.dir.y + tilt(rng), r.dir.z};
            rays.push_back(r);
        }
    SceneParams off;
    off.ray_space = RaySpaceTrees::off;
    const Scene without(soup.mesh(), areas, off, 2);
    for (const std::size_t sort_above : {std::size_t(0), std::size_t(1) << 40}) {  // both batch orders
        SceneParams always;
        always.ray_space = RaySpaceTrees::always;
        always.sort_above_bytes = sort_above;
        const Scene with(soup.mesh(), areas, always, 2);
        ASSERT_NE(with.space_tree(0), nullptr);
        ASSERT_NE(with.space_tree(1), nullptr);
        ASSERT_EQ(without.space_tree(0), nullptr);
        for (const Mode mode : {Mode::closest, Mode::any})
            for (const int threads : {1, 2}) {
                std::vector<Hit> got(rays.size()), want(rays.size());
                with.trace(rays, mode, got, {}, {}, threads);
                without.trace(rays, mode, want, {}, {}, threads);
                for (std::size_t i = 0; i < rays.size(); ++i) {
                    const std::string what = std::string(kModeNames[std::size_t(mode)]) + " ray " + std::to_string(i);
                    ASSERT_EQ(got[i].found(), want[i].found()) << what;
                    if (mode == Mode::closest) expect_same(got[i], want[i], what);
                }
            }
    }
}
