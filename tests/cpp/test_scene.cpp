#include <gtest/gtest.h>

#include <random>

#include "bvhlab/scene.h"
#include "random_scene.h"

using namespace bvhlab;

TEST(Scene, AnswersExactlyAsTheGlobalBvhForEveryIndexKind) {
    const auto soup = test::random_soup(31, 3000);
    const PlaneArea plane({5, 5, -1}, {0.1f, 0.2f, 1}, 5, 4, 12);
    const PointArea point({4, 6, 2}, {0.3f, -0.2f, 1}, 70, 50, 0.5f, 9);
    const InfluenceArea* areas[] = {&plane, &point};
    // Rays of the areas (origins on the rectangle / near plane), tilted a little, plus random ones.
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<Ray> rays = test::random_rays(7, 3000);
    for (int i = 0; i < 3000; ++i) {
        const float x = 2.5f * u(rng), y = 2 * u(rng);
        const DVec3 o = plane.frame().world({x, y, 0});
        const Vec3 d = plane.direction_at({});
        rays.push_back({{float(o.x), float(o.y), float(o.z)}, 0, {d.x + 0.01f * u(rng), d.y, d.z}, kInf});
        const DVec3 q = point.frame().world({0.5 * x * 0.5, 0.5 * y * 0.4, 0.5});
        const Vec3 e = point.direction_at({float(q.x), float(q.y), float(q.z)});
        rays.push_back({{float(q.x), float(q.y), float(q.z)}, i % 3 ? 0.0f : -1.0f, e, i % 5 ? kInf : 4.0f});
    }
    for (const IndexKind kind : {IndexKind::list, IndexKind::octree, IndexKind::grid, IndexKind::kdtree}) {
        SceneParams params;
        params.index = kind;
        const Scene scene(soup.mesh(), areas, params, 2);
        std::vector<Hit> hits(rays.size()), reference(rays.size());
        std::vector<SceneRayStats> stats(rays.size());
        scene.trace(rays, Mode::closest, hits, stats);
        scene.global().intersect(rays, Mode::closest, reference);
        int local = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            ASSERT_EQ(hits[i].t, reference[i].t) << "ray " << i;
            ASSERT_EQ(hits[i].prim, reference[i].prim) << "ray " << i;
            local += stats[i].resolved_locally;
        }
        EXPECT_GT(local, 1000);
    }
}
