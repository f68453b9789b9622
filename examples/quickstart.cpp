#include <bvhlab/triangle_bvh.h>
#include <cstdio>

int main() {
    const bvhlab::Vec3 vertices[] = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {0, 0, 1}, {1, 0, 1}, {0, 1, 1}};
    const bvhlab::Face faces[] = {{0, 1, 2}, {4, 5, 6}, {1, 3, 2}};
    const bvhlab::TriangleBvh bvh(bvhlab::Mesh{vertices, faces});
    const bvhlab::Ray ray{{0.2f, 0.2f, 2.0f}, 0.0f, {0, 0, -1}, bvhlab::kInf};
    bvhlab::TraversalStats stats;
    const bvhlab::Hit hit = bvh.intersect<bvhlab::Mode::closest>(ray, stats);
    std::printf("hit triangle %d at t = %g after %u box tests\n", hit.prim, hit.t, stats.box_tests);
}
