#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "bvhlab/reference.h"
#include "bvhlab/triangle_bvh.h"
#include "random_scene.h"

using namespace bvhlab;

namespace {

// Every primitive slot lies in exactly one leaf, every child's box in its parent's, every
// leaf no larger than the collapse allows (or the binary leaf it was).
template <int N>
void expect_well_formed(const WideBvh<N>& wide, const Bvh& bvh, int max_leaf) {
    std::vector<int> covered(bvh.prim_ids.size());
    std::uint32_t largest_binary_leaf = 0;
    for (const Node& n : bvh.nodes) largest_binary_leaf = std::max(largest_binary_leaf, n.count);
    wide.for_each_node([&](std::uint32_t i, const Aabb& box, int) {
        const WideNode<N>& node = wide.nodes[i];
        ASSERT_GE(node.children(), 1);
        for (int c = 0; c < N; ++c) {
            if (c >= node.children()) {
                EXPECT_EQ(node.first[c], kEmptySlot);
                continue;
            }
            EXPECT_TRUE(box.contains(node.child_bounds(c)));
            if (node.count[c] == 0) continue;
            EXPECT_LE(node.count[c], std::max<std::uint32_t>(std::uint32_t(max_leaf), largest_binary_leaf));
            for (std::uint32_t k = node.first[c]; k < node.first[c] + node.count[c]; ++k) ++covered[k];
        }
    });
    for (std::size_t k = 0; k < covered.size(); ++k) EXPECT_EQ(covered[k], 1) << "slot " << k;
}

}  // namespace

TEST(Wide, CollapseIsWellFormed) {
    for (std::uint32_t seed = 1; seed <= 4; ++seed) {
        const auto soup = test::random_soup(seed, 200 * int(seed));
        for (const int width : {4, 8}) {
            BuildParams params;
            params.width = width;
            params.collapse.max_leaf_size = int(seed);
            const TriangleBvh bvh(soup.mesh(), params, 1);
            const Bvh& binary = bvh.bvh();
            const auto sah = [&](const Aabb& b) { return double(b.half_area()) / binary.nodes[0].bounds().half_area(); };
            if (width == 4) expect_well_formed(collapse<4>(binary, sah, {}, params.collapse, 1), binary, int(seed));
            else expect_well_formed(collapse<8>(binary, sah, {}, params.collapse, 1), binary, int(seed));
            EXPECT_LT(bvh.traced_node_count(), binary.node_count());
        }
    }
}

TEST(Wide, LoneLeafIsOneNode) {
    const std::vector<Vec3> v{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
    const std::vector<Face> f{{0, 1, 2}};
    BuildParams params;
    params.width = 8;
    const TriangleBvh bvh(Mesh{v, f}, params);
    ASSERT_EQ(bvh.wide8().node_count(), 1u);
    EXPECT_EQ(bvh.wide8().nodes[0].children(), 1);
    NoStats none;
    EXPECT_EQ(bvh.intersect<Mode::closest>({{0.2f, 0.2f, 1}, 0, {0, 0, -1}, kInf}, none).prim, 0);
}

TEST(Wide, SameTreeForAnyThreadCount) {
    const auto soup = test::random_soup(21, 30000);
    for (const int width : {4, 8}) {
        BuildParams params;
        params.width = width;
        params.parallel_threshold = 512;
        const TriangleBvh one(soup.mesh(), params, 1), two(soup.mesh(), params, 2);
        ASSERT_EQ(one.traced_node_count(), two.traced_node_count());
        const void* a = width == 4 ? static_cast<const void*>(one.wide4().nodes.data()) : one.wide8().nodes.data();
        const void* b = width == 4 ? static_cast<const void*>(two.wide4().nodes.data()) : two.wide8().nodes.data();
        const std::size_t bytes = width == 4 ? one.wide4().memory_bytes() : one.wide8().memory_bytes();
        EXPECT_EQ(std::memcmp(a, b, bytes), 0);
    }
}

TEST(Wide, NodeCostTradesNodesForLeaves) {
    const auto soup = test::random_soup(5, 5000);
    BuildParams cheap, dear;
    cheap.width = dear.width = 8;
    cheap.collapse.node_cost = 0;
    dear.collapse.node_cost = 64;
    const TriangleBvh a(soup.mesh(), cheap, 1), b(soup.mesh(), dear, 1);
    EXPECT_GT(a.traced_node_count(), b.traced_node_count());
}

TEST(Wide, BadCollapseParametersAreNamed) {
    BuildParams params;
    params.collapse.node_cost = -1;
    EXPECT_THROW(params.validate(), std::invalid_argument);
    params = {};
    params.width = 16;
    try {
        params.validate();
        FAIL();
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("width"), std::string::npos);
    }
}
