#include "bvhlab/clip.h"

#include <algorithm>
#include <cmath>

namespace bvhlab {
namespace {

// The point p of the edge a-b (in double), as the box of where the edge may cross: wider than
// p's own rounding to float (the relative step 2^-22; the smallest normal float near zero) and
// than the double arithmetic's error, which scales with the edge's ends.
void extend_rounded(Aabb& part, const double p[3], const Vec3& a, const Vec3& b, int axis, float position) {
    Vec3 lo, hi;
    for (int k = 0; k < 3; ++k) {
        if (k == axis) {
            lo[k] = hi[k] = position;
            continue;
        }
        const double slack = std::fabs(p[k]) * 0x1p-22 + (std::fabs(a[k]) + std::fabs(b[k])) * 0x1p-40 + 0x1p-126;
        lo[k] = float(p[k] - slack);
        hi[k] = float(p[k] + slack);
    }
    part.extend(lo);
    part.extend(hi);
}

Aabb intersection(const Aabb& a, const Aabb& b) {
    const Aabb c{max(a.lo, b.lo), min(a.hi, b.hi)};
    return c.empty() ? Aabb{} : c;
}

}  // namespace

void split_triangle(const Triangle& tri, const Aabb& box, int axis, float position, Aabb& left, Aabb& right) {
    left = right = Aabb{};
    const Vec3 v[3] = {tri.v0, tri.v1, tri.v2};
    for (int i = 0; i < 3; ++i) {
        const Vec3 a = v[i], b = v[(i + 1) % 3];
        if (a[axis] <= position) left.extend(a);
        if (a[axis] >= position) right.extend(a);
        if ((a[axis] < position && b[axis] > position) || (a[axis] > position && b[axis] < position)) {
            const double t = (double(position) - a[axis]) / (double(b[axis]) - a[axis]);
            const double p[3] = {a.x + t * (double(b.x) - a.x), a.y + t * (double(b.y) - a.y),
                                 a.z + t * (double(b.z) - a.z)};
            extend_rounded(left, p, a, b, axis, position);
            extend_rounded(right, p, a, b, axis, position);
        }
    }
    Aabb below = box, above = box;
    below.hi[axis] = std::min(below.hi[axis], position);
    above.lo[axis] = std::max(above.lo[axis], position);
    left = intersection(left, below);
    right = intersection(right, above);
}

}  // namespace bvhlab
