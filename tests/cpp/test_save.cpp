#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include "bvhlab/scene.h"
#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

void expect_same_answers(const TriangleBvh& a, const TriangleBvh& b, const std::vector<Ray>& rays) {
    for (const Mode mode : {Mode::closest, Mode::any, Mode::all}) {
        std::vector<Hit> x(rays.size()), y(rays.size());
        std::vector<TraversalStats> sx(rays.size()), sy(rays.size());
        a.intersect(rays, mode, x, sx);
        b.intersect(rays, mode, y, sy);
        for (std::size_t i = 0; i < rays.size(); ++i) {
            ASSERT_EQ(std::memcmp(&x[i], &y[i], sizeof(Hit)), 0) << "ray " << i;
            ASSERT_EQ(sx[i].box_tests, sy[i].box_tests) << "ray " << i;
            ASSERT_EQ(sx[i].triangle_tests, sy[i].triangle_tests) << "ray " << i;
        }
    }
}

// The type and message of what `load` throws.
template <class Load>
std::string refusal(Load&& load) {
    try {
        load();
    } catch (const ArchiveError& e) {
        return std::string("ArchiveError: ") + e.what();
    } catch (const AreaError& e) {
        return std::string("AreaError: ") + e.what();
    }
    return "(no error)";
}

}  // namespace

TEST(Save, TreesOfEveryWidthAnswerAsBeforeAfterALoad) {
    const auto soup = test::random_soup(3, 2000);
    const auto rays = test::random_rays(4, 2000);
    const PlaneArea area({5, 5, -1}, {0.1f, 0.2f, 1}, 5, 4, 12);
    for (const int width : {2, 4, 8}) {
        for (const bool pah : {false, true}) {
            BuildParams params;
            params.width = width;
            params.heuristic = pah ? Heuristic::pah : Heuristic::sah;
            const TriangleBvh built(soup.mesh(), params, 2, &area);
            const std::string file = built.save();
            const TriangleBvh loaded = TriangleBvh::load(file);
            EXPECT_EQ(loaded.width(), width);
            EXPECT_EQ(loaded.triangle_count(), built.triangle_count());
            EXPECT_EQ(loaded.memory_bytes(), built.memory_bytes());
            EXPECT_EQ(loaded.sah_cost(), built.sah_cost());
            expect_same_answers(built, loaded, rays);
            EXPECT_EQ(loaded.save(), file);  // a loaded tree saves to the same bytes
        }
    }
    const TriangleBvh empty(soup.mesh(), {}, 0, nullptr, nullptr, std::span<const std::uint32_t>{});
    const TriangleBvh loaded = TriangleBvh::load(empty.save());
    EXPECT_TRUE(loaded.bvh().empty());
}

TEST(Save, DamagedOrForeignFilesAreRefusedByName) {
    const auto soup = test::random_soup(5, 300);
    const std::string file = TriangleBvh(soup.mesh()).save();
    const auto load = [](std::string bytes) { return [bytes] { (void)TriangleBvh::load(bytes, "tree.bin"); }; };
    std::string flipped = file;
    flipped[flipped.size() / 2] ^= 0x10;
    EXPECT_NE(refusal(load(flipped)).find("ArchiveError: tree.bin: corrupt BVH file: the checksum does not match"), std::string::npos);
    EXPECT_NE(refusal(load(file.substr(0, file.size() - 5))).find("present (truncated"), std::string::npos);
    EXPECT_NE(refusal(load("solid cube\nfacet normal 0 0 1\n")).find("not a bvhlab BVH file"), std::string::npos);
    EXPECT_NE(refusal(load("")).find("signature"), std::string::npos);
    std::string newer = file;
    newer[8] = char(kArchiveVersion + 1);
    EXPECT_NE(refusal(load(newer)).find("format version " + std::to_string(kArchiveVersion + 1) + " by a newer"),
              std::string::npos);
    std::string older = file;
    older[8] = 0;
    EXPECT_NE(refusal(load(older)).find("format version 0 is no longer read"), std::string::npos);
    const PlaneArea area({5, 5, -1}, {0, 0, 1}, 5, 4, 12);
    const InfluenceArea* areas[] = {&area};
    const std::string scene = Scene(soup.mesh(), areas).save();
    EXPECT_NE(refusal(load(scene)).find("it holds a scene file"), std::string::npos);
    EXPECT_NE(refusal([&] { (void)Scene::load(file, areas); }).find("it holds a BVH file"), std::string::npos);
}

TEST(Save, ALoadedTreeWhoseIndicesLeaveItsArraysIsRefused) {
    // Files whose checksum is right but whose tree is not (made by hand): the load's structure
    // checks, not the traversal, find them.
    const auto soup = test::random_soup(6, 300);
    BuildParams params;
    params.width = 2;
    const TriangleBvh built(soup.mesh(), params);
    const auto file_of = [&](const Bvh& tree) {
        ArchiveWriter out(ArchiveKind::triangle_bvh);
        out.value(std::int32_t(2));
        out.value(std::uint64_t(built.triangle_count()));
        out.array(tree.nodes);
        out.array(tree.prim_ids);
        for (int w = 0; w < 2; ++w) {
            out.value(std::uint64_t(0));
            out.value(Node{});
        }
        out.array(std::vector<Triangle>(built.triangle_count()));
        out.value(std::uint64_t(0));
        out.value(BuildTimings{});
        return out.finish();
    };
    // The root its own child (a walk would never end), and the root's children in the padding
    // slot (found by the load fuzzer: the padding then led back to the root).
    for (const std::uint32_t first : {0u, 1u}) {
        Bvh bad = built.bvh();
        bad.nodes[0].first = first;
        EXPECT_NE(refusal([&] { (void)TriangleBvh::load(file_of(bad)); }).find("binary node 0 points outside the tree"),
                  std::string::npos)
            << "children at " << first;
    }
}

TEST(Save, ScenesAnswerAsBeforeAfterALoadAndKnowTheirAreas) {
    const auto soup = test::random_soup(31, 3000);
    const PlaneArea plane({5, 5, -1}, {0.1f, 0.2f, 1}, 5, 4, 12);
    const PointArea point({4, 6, 2}, {0.3f, -0.2f, 1}, 70, 50, 0.5f, 9);
    const PlaneArea outside_mesh({50, 50, 50}, {0, 0, 1}, 1, 1, 1);
    const InfluenceArea* areas[] = {&plane, &point};
    std::vector<Ray> rays = test::random_rays(8, 2000);
    for (int i = 0; i < 2000; ++i) {
        const DVec3 o = plane.frame().world({(i % 50) * 0.1 - 2.5, (i / 50) * 0.1 - 2, 0});
        const Vec3 d = plane.direction_at({});
        rays.push_back({{float(o.x), float(o.y), float(o.z)}, 0, d, kInf});
        // From the point area's eye (its rays too).
        const DVec3 e = point.frame().origin, w = point.frame().world({(i % 40) * 0.01 - 0.2, (i / 40) * 0.01 - 0.2, 1});
        rays.push_back({{float(e.x), float(e.y), float(e.z)}, 0, {float(w.x - e.x), float(w.y - e.y), float(w.z - e.z)}, kInf});
    }
    for (const IndexKind kind : {IndexKind::list, IndexKind::kdtree}) {
        SceneParams params;
        params.index = kind;
        const Scene built(soup.mesh(), areas, params, 2);
        const std::string file = built.save();
        const std::unique_ptr<Scene> loaded = Scene::load(file, areas);
        for (const Mode mode : {Mode::closest, Mode::any}) {
            std::vector<Hit> x(rays.size()), y(rays.size()), z(rays.size());
            std::vector<SceneRayStats> sx(rays.size()), sy(rays.size());
            built.trace(rays, mode, x, sx);
            loaded->trace(rays, mode, y, sy);
            loaded->trace(rays, mode, z);
            for (std::size_t i = 0; i < rays.size(); ++i) {
                ASSERT_EQ(std::memcmp(&x[i], &y[i], sizeof(Hit)), 0) << "ray " << i;
                // Any hit may be another hit in another order (coherent, without counters).
                if (mode == Mode::closest) {
                    ASSERT_EQ(std::memcmp(&x[i], &z[i], sizeof(Hit)), 0) << "ray " << i;
                }
                ASSERT_EQ(x[i].found(), z[i].found()) << "ray " << i;
                ASSERT_EQ(sx[i].area, sy[i].area) << "ray " << i;
                ASSERT_EQ(sx[i].local.box_tests, sy[i].local.box_tests) << "ray " << i;
                ASSERT_EQ(sx[i].lookup.nodes_visited, sy[i].lookup.nodes_visited) << "ray " << i;
                ASSERT_EQ(sx[i].lookup.volume_tests, sy[i].lookup.volume_tests) << "ray " << i;
                ASSERT_EQ(sx[i].resolved_locally, sy[i].resolved_locally) << "ray " << i;
            }
        }
        EXPECT_EQ(loaded->save(), file);
        const InfluenceArea* swapped[] = {&point, &plane};
        EXPECT_NE(refusal([&] { (void)Scene::load(file, swapped); }).find("AreaError: area 0 is not the one"), std::string::npos);
        const InfluenceArea* fewer[] = {&plane};
        EXPECT_NE(refusal([&] { (void)Scene::load(file, fewer); }).find("AreaError: the saved scene has 2 area(s), 1 given"), std::string::npos);
        const InfluenceArea* other[] = {&plane, &outside_mesh};
        EXPECT_NE(refusal([&] { (void)Scene::load(file, other); }).find("AreaError: area 1 is not the one"), std::string::npos);
    }
}
