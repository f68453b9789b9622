#include <gtest/gtest.h>

#include <random>
#include <span>
#include <vector>

#include "bvhlab/scene.h"
#include "bvhlab/toplevel.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

// A scene's answers to `rays` three ways (closest with counters, closest, any) and the global
// BVH's closest hits, for the tests to compare.
struct SceneTraces {
    std::vector<Hit> counted, fast, any, reference;
    std::vector<SceneRayStats> stats;
};
SceneTraces trace_three_ways(const Scene& scene, std::span<const Ray> rays) {
    SceneTraces t;
    for (auto* h : {&t.counted, &t.fast, &t.any, &t.reference}) h->resize(rays.size());
    t.stats.resize(rays.size());
    scene.trace(rays, Mode::closest, t.counted, t.stats);
    scene.trace(rays, Mode::closest, t.fast);
    scene.trace(rays, Mode::any, t.any);
    scene.global().intersect(rays, Mode::closest, t.reference);
    return t;
}

}  // namespace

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
        params.sort_above_bytes = kind == IndexKind::grid ? 0 : SceneParams{}.sort_above_bytes;  // both batch orders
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
        // Without counters the batch runs in coherent order: the same answers, in
        // the caller's order, for any thread count.
        for (const int threads : {1, 2}) {
            std::vector<Hit> fast(rays.size()), any(rays.size());
            scene.trace(rays, Mode::closest, fast, {}, {}, threads);
            scene.trace(rays, Mode::any, any, {}, {}, threads);
            for (std::size_t i = 0; i < rays.size(); ++i) {
                ASSERT_EQ(fast[i].t, reference[i].t) << "ray " << i;
                ASSERT_EQ(fast[i].prim, reference[i].prim) << "ray " << i;
                ASSERT_EQ(fast[i].u, reference[i].u) << "ray " << i;
                ASSERT_EQ(fast[i].v, reference[i].v) << "ray " << i;
                ASSERT_EQ(any[i].found(), reference[i].found()) << "ray " << i;
            }
        }
    }
}

// More areas than a batch tests one by one: the coherent pass asks the index.
TEST(Scene, ManyAreasAnswerExactlyInCoherentOrder) {
    const auto soup = test::random_soup(32, 2000);
    std::vector<PlaneArea> planes;
    std::vector<PointArea> points;
    for (int i = 0; i < 4; ++i) {
        planes.emplace_back(Vec3{5, 5, -1.0f + float(i)}, Vec3{0.1f * float(i), 0.2f, 1}, 5, 4, 12);
        points.emplace_back(Vec3{4, 6, 2.0f + float(i)}, Vec3{0.3f, -0.2f, 1}, 60, 50, 0.5f, 9);
    }
    std::vector<const InfluenceArea*> areas;
    for (int i = 0; i < 4; ++i) areas.insert(areas.end(), {&planes[std::size_t(i)], &points[std::size_t(i)]});
    std::mt19937 rng(8);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<Ray> rays = test::random_rays(9, 2000);
    for (int i = 0; i < 4000; ++i) {
        const InfluenceArea& a = *areas[std::size_t(i) % areas.size()];
        const DVec3 o = a.frame().world({0.4 * u(rng), 0.4 * u(rng), 0.6});
        const Vec3 p{float(o.x), float(o.y), float(o.z)};
        rays.push_back({p, i % 3 ? 0.0f : -1.0f, a.direction_at(p), i % 5 ? kInf : 4.0f});
    }
    // The same areas' rays in scanline order of each window, a few random rays last: an order
    // coherent already, which a sorted batch traces as given.
    std::vector<Ray> scanlines;
    for (std::size_t k = 0; k < areas.size(); ++k) {
        for (int y = 0; y < 50; ++y) {
            for (int x = 0; x < 50; ++x) {
                const int i = int(scanlines.size());
                const DVec3 o = areas[k]->frame().world({0.8 * (x / 49.0 - 0.5), 0.8 * (y / 49.0 - 0.5), 0.6});
                const Vec3 p{float(o.x), float(o.y), float(o.z)};
                scanlines.push_back({p, i % 3 ? 0.0f : -1.0f, areas[k]->direction_at(p), i % 5 ? kInf : 4.0f});
            }
        }
    }
    const std::vector<Ray> few = test::random_rays(10, 500);
    scanlines.insert(scanlines.end(), few.begin(), few.end());
    for (const std::vector<Ray>* batch : {&rays, &scanlines}) {
        for (const IndexKind kind : {IndexKind::octree, IndexKind::kdtree}) {
            SceneParams params;
            params.index = kind;
            // Both batch orders: the caller's, and sorted (or as given, where coherent already).
            params.sort_above_bytes = kind == IndexKind::kdtree ? 0 : SceneParams{}.sort_above_bytes;
            const Scene scene(soup.mesh(), areas, params, 2);
            const std::size_t n = batch->size();
            std::vector<Hit> fast(n), reference(n), any(n), any_reference(n);
            scene.trace(*batch, Mode::closest, fast);
            scene.trace(*batch, Mode::any, any);
            scene.global().intersect(*batch, Mode::closest, reference);
            scene.global().intersect(*batch, Mode::any, any_reference);
            for (std::size_t i = 0; i < n; ++i) {
                ASSERT_EQ(fast[i].t, reference[i].t) << "ray " << i;
                ASSERT_EQ(fast[i].prim, reference[i].prim) << "ray " << i;
                ASSERT_EQ(any[i].found(), any_reference[i].found()) << "ray " << i;
            }
        }
    }
}

// A volume that holds every triangle: what is left of a ray past it is never traced, though
// the scene's box reaches beyond the volume, and the answers stay the global BVH's (segments to
// infinity, from behind the origin, tilted rays).
TEST(Scene, NothingBeyondAVolumeThatHoldsTheMesh) {
    // Triangles in a ball of radius 4 around (5, 5, 5), framed by an oblique plane area as the
    // benchmark frames its meshes: the ball's bounding box has corners outside the volume.
    std::mt19937 rng(10);
    std::uniform_real_distribution<float> u(-1, 1);
    test::Soup soup;
    while (soup.faces.size() < 2000) {
        const Vec3 c{u(rng), u(rng), u(rng)};
        if (length(c) > 0.85f) continue;
        const auto base = std::uint32_t(soup.vertices.size());
        for (int k = 0; k < 3; ++k)
            soup.vertices.push_back(Vec3{5, 5, 5} + (c + Vec3{0.1f * u(rng), 0.1f * u(rng), 0.1f * u(rng)}) * 4.0f);
        soup.faces.push_back({base, base + 1, base + 2});
    }
    const Vec3 d = Vec3{-0.48f, -0.6f, -0.64f};
    const PlaneArea plane(Vec3{5, 5, 5} - d * 4.4f, d, 8, 8, 8.8f);
    const InfluenceArea* areas[] = {&plane};
    std::vector<Ray> rays;
    for (int i = 0; i < 6000; ++i) {
        const DVec3 o = plane.frame().world({4 * u(rng), 4 * u(rng), 0.0});
        const Vec3 p{float(o.x), float(o.y), float(o.z)};
        Vec3 dir = d;
        if (i % 7 == 3) dir = dir + Vec3{0.02f * u(rng), 0.02f * u(rng), 0};  // within the affinity
        rays.push_back({p, i % 5 == 1 ? -3.0f : 0.0f, dir, kInf});
    }
    const Scene scene(soup.mesh(), areas, {}, 2);
    const auto [counted, fast, any, reference, stats] = trace_three_ways(scene, rays);
    int misses = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        ASSERT_EQ(fast[i].t, reference[i].t) << "ray " << i;
        ASSERT_EQ(fast[i].prim, reference[i].prim) << "ray " << i;
        ASSERT_EQ(counted[i].prim, reference[i].prim) << "ray " << i;
        ASSERT_EQ(any[i].found(), reference[i].found()) << "ray " << i;
        if (stats[i].area < 0 || reference[i].found() || rays[i].tmin < 0) continue;
        ++misses;
        ASSERT_EQ(stats[i].fallback.box_tests, 0u) << "ray " << i << " was traced past the volume";
    }
    EXPECT_GT(misses, 1000);
}

TEST(TopLevelIndex, CellsCoverTheVolumesAndListWhatLookupsFind) {
    const PlaneArea plane({5, 5, -1}, {0.1f, 0.2f, 1}, 5, 4, 12);
    const PointArea point({4, 6, 2}, {0.3f, -0.2f, 1}, 70, 50, 0.5f, 9);
    const PlaneArea side({-2, 5, 5}, {1, 0, 0}, 6, 6, 14);
    const InfluenceArea* areas[] = {&plane, &point, &side};
    Aabb bounds;
    for (const InfluenceArea* a : areas) bounds.extend(a->bounds());
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0, 1);
    for (const IndexKind kind : {IndexKind::list, IndexKind::octree, IndexKind::grid, IndexKind::kdtree}) {
        IndexParams params;
        params.max_depth = 4;
        params.resolution = 6;
        const auto index = make_index(kind, areas, params);
        const std::vector<IndexCell> cells = index->cells();
        ASSERT_FALSE(cells.empty());
        EXPECT_EQ(cells.size(), index->stats().leaves);
        double volume = 0;
        for (const IndexCell& c : cells) {
            EXPECT_LE(c.certain, c.listed);
            EXPECT_LE(c.listed, 3u);
            const Vec3 e = c.box.extent();
            volume += double(e.x) * e.y * e.z;
        }
        const Vec3 e = bounds.extent();
        if (kind != IndexKind::kdtree) {
            EXPECT_NEAR(volume, double(e.x) * e.y * e.z, 1e-3 * volume);
        }
        for (int i = 0; i < 4000; ++i) {
            const Vec3 p = bounds.lo + Vec3{u(rng) * e.x, u(rng) * e.y, u(rng) * e.z};
            std::uint32_t found[3];
            LookupStats st;
            const std::size_t n = index->lookup(p, found, st);
            std::uint32_t most = 0;
            bool covered = false;
            for (const IndexCell& c : cells) {
                const float pad = 1e-4f * length(e);
                if (p.x < c.box.lo.x - pad || p.y < c.box.lo.y - pad || p.z < c.box.lo.z - pad ||
                    p.x > c.box.hi.x + pad || p.y > c.box.hi.y + pad || p.z > c.box.hi.z + pad)
                    continue;
                covered = true;
                most = std::max(most, c.listed);
            }
            ASSERT_TRUE(covered) << "kind " << int(kind) << " point " << i;
            ASSERT_LE(n, most) << "kind " << int(kind) << " point " << i;
        }
    }
}

TEST(Scene, RaysFromAPointAreasEyeAreItsRays) {
    // A light at the eye, the soup in its frustum beyond `near`, and triangles between the eye
    // and the near plane (the cap), which only the eye's rays cross before the volume.
    auto soup = test::random_soup(41, 2000);
    const Vec3 eye{5, 5, -6};
    for (int i = 0; i < 40; ++i) {
        const float s = 0.05f * float(i % 7), z = -5.2f + 0.1f * float(i % 9);
        const auto base = std::uint32_t(soup.vertices.size());
        soup.vertices.insert(soup.vertices.end(), {Vec3{4.7f + s, 4.7f, z}, Vec3{5.3f + s, 4.8f, z}, Vec3{5, 5.4f - s, z + 0.05f}});
        soup.faces.push_back({base, base + 1, base + 2});
    }
    const PointArea light(eye, {0, 0, 1}, 70, 70, 3, 20);
    const PlaneArea other({5, 5, -1}, {0.1f, 0.2f, 1}, 5, 4, 12);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> u(-1, 1);
    std::vector<Ray> rays;
    const float jitter = 1e-6f;
    for (int i = 0; i < 4000; ++i) {
        const Vec3 d{0.75f * u(rng), 0.75f * u(rng), 1};  // inside the 70-degree cone (tan 35 = 0.70) or just out
        const Vec3 o = i % 3 ? eye : eye + Vec3{jitter * u(rng), jitter * u(rng), jitter * u(rng)};
        const float tmin = i % 11 == 0 ? -2.0f : 0.0f, tmax = i % 5 == 0 ? 0.4f + 20 * (u(rng) + 1) : kInf;
        rays.push_back({o, tmin, d, tmax});
    }
    for (const bool light_first : {true, false}) {
        const InfluenceArea* areas[] = {light_first ? static_cast<const InfluenceArea*>(&light) : &other,
                                        light_first ? static_cast<const InfluenceArea*>(&other) : &light};
        const std::int32_t index = light_first ? 0 : 1;
        for (const IndexKind kind : {IndexKind::list, IndexKind::octree}) {
            SceneParams params;
            params.index = kind;
            const Scene scene(soup.mesh(), areas, params, 2);
            const auto [hits, fast, any, reference, stats] = trace_three_ways(scene, rays);
            int from_eye = 0, local = 0, in_cap = 0;
            for (std::size_t i = 0; i < rays.size(); ++i) {
                ASSERT_EQ(hits[i].t, reference[i].t) << "ray " << i;
                ASSERT_EQ(hits[i].prim, reference[i].prim) << "ray " << i;
                ASSERT_EQ(fast[i].t, reference[i].t) << "ray " << i;
                ASSERT_EQ(fast[i].prim, reference[i].prim) << "ray " << i;
                ASSERT_EQ(fast[i].u, reference[i].u) << "ray " << i;
                ASSERT_EQ(any[i].found(), reference[i].found()) << "ray " << i;
                const Vec3& d = rays[i].dir;
                const bool in_cone = std::fabs(d.x) <= 0.70020754f * d.z && std::fabs(d.y) <= 0.70020754f * d.z;
                if (std::fabs(std::fabs(d.x) - 0.7002f) < 1e-3f || std::fabs(std::fabs(d.y) - 0.7002f) < 1e-3f) continue;
                ASSERT_EQ(stats[i].area == index, in_cone) << "ray " << i;
                from_eye += stats[i].area == index;
                local += stats[i].resolved_locally;
                in_cap += stats[i].resolved_locally && hits[i].found() && hits[i].t * d.z < 3;
            }
            EXPECT_GT(from_eye, 3000);
            EXPECT_GT(local, 2500);
            EXPECT_GT(in_cap, 100);  // hits before the near plane, found in the local BVH
        }
    }
    // An earlier area whose volume holds the eye, of the light's direction: the eye's rays near
    // that direction are affine to it too, and a coherent batch gives them to the light.
    const PlaneArea around({5, 5, -7}, {0, 0, 1}, 8, 8, 30);
    const InfluenceArea* both[] = {&around, &light};
    ASSERT_TRUE(around.contains(eye, 0));
    const Scene scene(soup.mesh(), both, {}, 2);
    const auto [counted, fast, any, reference, stats] = trace_three_ways(scene, rays);
    int to_around = 0;
    for (std::size_t i = 0; i < rays.size(); ++i) {
        ASSERT_EQ(fast[i].t, reference[i].t) << "ray " << i;
        ASSERT_EQ(fast[i].prim, reference[i].prim) << "ray " << i;
        ASSERT_EQ(fast[i].u, reference[i].u) << "ray " << i;
        ASSERT_EQ(any[i].found(), reference[i].found()) << "ray " << i;
        to_around += stats[i].area == 0;
    }
    EXPECT_GT(to_around, 20);  // the ray by ray path's rule: the first area, in order
}

// A volume that meets every triangle without holding them all (each reaches far outside): the
// local BVH then has every triangle and answers each affine ray's whole segment (from behind
// its origin, to infinity, tilted), never the global BVH; after a save and load as well.
TEST(Scene, ALocalBvhWithEveryTriangleAnswersTheWholeSegment) {
    std::mt19937 rng(12);
    std::uniform_real_distribution<float> u(-1, 1);
    test::Soup soup;
    for (std::uint32_t i = 0; i < 1500; ++i) {  // a vertex in the volume, two anywhere near it
        soup.vertices.push_back({5 + 2.5f * u(rng), 5 + 2.5f * u(rng), 5 + 5 * u(rng)});
        for (int k = 0; k < 2; ++k) soup.vertices.push_back({5 + 9 * u(rng), 5 + 9 * u(rng), 5 + 12 * u(rng)});
        soup.faces.push_back({3 * i, 3 * i + 1, 3 * i + 2});
    }
    const PlaneArea plane({5, 5, -1}, {0, 0, 1}, 6, 6, 12);
    const InfluenceArea* areas[] = {&plane};
    const Scene scene(soup.mesh(), areas, {}, 2);
    ASSERT_NE(scene.local(0), nullptr);
    ASSERT_EQ(scene.local(0)->triangle_count(), scene.global().triangle_count());
    // Without a ray-space tree, the area's rays of its own direction go whole, as packets, through
    // its local tree from wherever they start: every fifth here starts outside the volume.
    SceneParams bare;
    bare.ray_space = RaySpaceTrees::off;
    const Scene packets(soup.mesh(), areas, bare, 2);
    std::vector<Ray> rays;
    for (int i = 0; i < 4000; ++i) {
        Vec3 o{5 + 3 * u(rng), 5 + 3 * u(rng), i % 2 ? -1.0f : 5 + 5 * u(rng)};
        if (i % 5 == 4) o = {5 + 8 * u(rng), 5 + 8 * u(rng), 5 + 14 * u(rng)};
        Vec3 d{0, 0, 1};
        if (i % 3 == 1) d = d + Vec3{0.03f * u(rng), 0.03f * u(rng), 0};  // within the affinity
        rays.push_back({o, i % 4 == 1 ? -20.0f : 0.0f, d, i % 5 == 2 ? 6.0f : kInf});
    }
    const std::unique_ptr<Scene> loaded = Scene::load(scene.save(), areas);
    std::vector<Hit> reference(rays.size()), any_reference(rays.size());
    scene.global().intersect(rays, Mode::closest, reference);
    scene.global().intersect(rays, Mode::any, any_reference);
    for (const Scene* s : {&scene, &packets, static_cast<const Scene*>(loaded.get())}) {
        std::vector<Hit> fast(rays.size()), counted(rays.size()), any(rays.size());
        std::vector<SceneRayStats> stats(rays.size());
        s->trace(rays, Mode::closest, fast);
        s->trace(rays, Mode::closest, counted, stats);
        s->trace(rays, Mode::any, any);
        int local = 0;
        for (std::size_t i = 0; i < rays.size(); ++i) {
            ASSERT_EQ(fast[i].t, reference[i].t) << "ray " << i;
            ASSERT_EQ(fast[i].prim, reference[i].prim) << "ray " << i;
            ASSERT_EQ(fast[i].u, reference[i].u) << "ray " << i;
            ASSERT_EQ(counted[i].prim, reference[i].prim) << "ray " << i;
            ASSERT_EQ(any[i].found(), any_reference[i].found()) << "ray " << i;
            if (stats[i].area < 0) continue;
            ++local;
            ASSERT_TRUE(stats[i].resolved_locally) << "ray " << i;
            ASSERT_EQ(stats[i].fallback.box_tests, 0u) << "ray " << i << " went to the global BVH";
        }
        EXPECT_GT(local, 2500);
    }
}
