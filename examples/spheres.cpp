// Your own primitives: a BVH over spheres. The builder takes boxes, so any primitive with a
// bounding box can be built over; the traversal hands each leaf's primitive slots to a
// callback, which tests the primitives and shortens the ray's segment on a hit. The answers
// are checked against testing every sphere.
#include <bvhlab/build.h>
#include <bvhlab/stats.h>
#include <bvhlab/traverse.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

struct Sphere {
    bvhlab::Vec3 centre;
    float radius;
};

// The nearer distance in [tmin, tmax] at which the ray meets the sphere, or infinity.
float hit_distance(const Sphere& s, const bvhlab::Ray& ray, float tmin, float tmax) {
    const bvhlab::Vec3 oc = ray.org - s.centre;
    const double a = bvhlab::dot(ray.dir, ray.dir), b = bvhlab::dot(oc, ray.dir);
    const double c = double(bvhlab::dot(oc, oc)) - double(s.radius) * s.radius;
    const double disc = b * b - a * c;
    if (disc < 0) return bvhlab::kInf;
    for (const double t : {(-b - std::sqrt(disc)) / a, (-b + std::sqrt(disc)) / a})
        if (t >= tmin && t <= tmax) return float(t);
    return bvhlab::kInf;
}

int main() {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> pos(0, 10), size(0.05f, 0.4f), dir(-1, 1);
    std::vector<Sphere> spheres(5000);
    std::vector<bvhlab::Aabb> boxes;
    for (Sphere& s : spheres) {
        s = {{pos(rng), pos(rng), pos(rng)}, size(rng)};
        const bvhlab::Vec3 r{s.radius, s.radius, s.radius};
        boxes.push_back({s.centre - r, s.centre + r});
    }
    const bvhlab::Bvh bvh = bvhlab::build(boxes);  // SAH, binary; prim_ids maps slots to spheres

    int rays = 0, hits = 0, differ = 0;
    for (; rays < 20000; ++rays) {
        const bvhlab::Ray ray{{pos(rng), pos(rng), -1}, 0, {dir(rng), dir(rng), 1}, bvhlab::kInf};
        int nearest = -1;
        bvhlab::NoStats stats;
        bvhlab::traverse<bvhlab::Mode::closest>(bvh, ray, stats, [&](std::uint32_t first, std::uint32_t count, float& tmax) {
            for (std::uint32_t i = first; i < first + count; ++i) {
                const std::uint32_t id = bvh.prim_ids[i];
                const float t = hit_distance(spheres[id], ray, ray.tmin, tmax);
                if (t < tmax || (t == tmax && t < bvhlab::kInf && int(id) < nearest)) {
                    tmax = t;
                    nearest = int(id);
                }
            }
            return false;  // closest hit: never stop early
        });
        int reference = -1;
        float best = bvhlab::kInf;
        for (std::size_t id = 0; id < spheres.size(); ++id) {
            const float t = hit_distance(spheres[id], ray, ray.tmin, best);
            if (t < best) {
                best = t;
                reference = int(id);
            }
        }
        hits += nearest >= 0;
        differ += nearest != reference;
    }
    std::printf("%d rays, %d hit a sphere, %d differ from testing every sphere\n", rays, hits, differ);
    return differ == 0 ? 0 : 1;
}
