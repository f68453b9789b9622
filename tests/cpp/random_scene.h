// Random triangle soups and rays shared by the C++ tests.
#pragma once

#include <random>
#include <vector>

#include "bvhlab/geometry.h"
#include "bvhlab/mesh.h"

namespace bvhlab::test {

struct Soup {
    std::vector<Vec3> vertices;
    std::vector<Face> faces;
    [[nodiscard]] Mesh mesh() const { return {vertices, faces}; }
};

// Triangles with a corner uniform in [0, 10]^3 and edges up to `size` (as the paper's Random
// scenes); every `shared`-th triangle reuses an edge of the previous one.
inline Soup random_soup(std::uint32_t seed, int count, float size = 1.0f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(0.0f, 10.0f), off(-size, size);
    Soup s;
    for (int i = 0; i < count; ++i) {
        const Vec3 a{pos(rng), pos(rng), pos(rng)};
        const Vec3 b = a + Vec3{off(rng), off(rng), off(rng)};
        const Vec3 c = b + Vec3{off(rng), off(rng), off(rng)};
        const auto base = std::uint32_t(s.vertices.size());
        s.vertices.insert(s.vertices.end(), {a, b, c});
        s.faces.push_back({base, base + 1, base + 2});
    }
    return s;
}

inline std::vector<Ray> random_rays(std::uint32_t seed, int count) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> pos(-2.0f, 12.0f), dir(-1.0f, 1.0f), len(0.0f, 20.0f);
    std::vector<Ray> rays;
    while (int(rays.size()) < count) {
        Ray r{{pos(rng), pos(rng), pos(rng)}, 0.0f, {dir(rng), dir(rng), dir(rng)}, kInf};
        if (r.dir.x == 0 && r.dir.y == 0 && r.dir.z == 0) continue;
        if (rays.size() % 3 == 1) r.tmax = len(rng);                 // bounded segments
        if (rays.size() % 5 == 3) r.tmin = -len(rng);                // segments starting behind the origin
        if (rays.size() % 7 == 2) r.dir = {0.0f, 0.0f, dir(rng) < 0 ? -1.0f : 1.0f};  // axis-aligned
        rays.push_back(r);
    }
    return rays;
}

}  // namespace bvhlab::test
