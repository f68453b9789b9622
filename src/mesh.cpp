#include "bvhlab/mesh.h"

#include "bvhlab/errors.h"
#include "bvhlab/lanes.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>
#include <string>

namespace bvhlab {
namespace {

[[noreturn]] void fail(const std::string& what) { throw MeshError(what); }
[[noreturn]] void refuse(const std::string& what) { throw RayError(what); }

std::string str(float v) {
    std::ostringstream s;
    s << v;
    return s.str();
}

constexpr const char* kAxis[3] = {"x", "y", "z"};

}  // namespace

void Mesh::validate() const {
    if (faces.empty()) fail("mesh has no faces");
    // One pass without branches (vectorised) decides; only a mesh it refuses is searched for
    // the first problem, to name it. |x| <= kMaxCoordinate is false for NaN and infinities.
    bool ok = true;
    for (const Vec3& v : vertices)
        ok &= (std::fabs(v.x) <= kMaxCoordinate) & (std::fabs(v.y) <= kMaxCoordinate) &
              (std::fabs(v.z) <= kMaxCoordinate);
    const std::size_t n = vertices.size();
    for (const Face& f : faces) ok &= (f[0] < n) & (f[1] < n) & (f[2] < n);
    if (ok) return;
    for (std::size_t i = 0; i < vertices.size(); ++i)
        for (int k = 0; k < 3; ++k) {
            if (!std::isfinite(vertices[i][k]))
                fail("vertex " + std::to_string(i) + " has a non-finite " + kAxis[k] + " coordinate (" +
                     str(vertices[i][k]) + ")");
            if (std::fabs(vertices[i][k]) > kMaxCoordinate)
                fail("vertex " + std::to_string(i) + " has " + kAxis[k] + " coordinate " + str(vertices[i][k]) +
                     ", beyond +-" + str(kMaxCoordinate) + ": box areas would overflow float (scale the mesh)");
        }
    for (std::size_t i = 0; i < faces.size(); ++i)
        for (int c = 0; c < 3; ++c)
            if (faces[i][c] >= vertices.size())
                fail("face " + std::to_string(i) + " corner " + std::to_string(c) + " is vertex " +
                     std::to_string(faces[i][c]) + ", out of range for " + std::to_string(vertices.size()) +
                     " vertices");
}

namespace {

// |d| >= 2^-126 |largest|, computed without a subnormal product (which costs a microcode
// assist on every ray); an overflow to infinity still compares right.
bool far_enough_apart(float d, float largest) { return d * 0x1p126f >= largest; }

}  // namespace

void validate_rays(std::span<const Ray> rays) {
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const Ray& r = rays[i];
        if (valid_ray(r)) continue;
        const std::string ray = "ray " + std::to_string(i) + ": ";
        for (int k = 0; k < 3; ++k) {
            if (!std::isfinite(r.org[k])) refuse(ray + "origin o" + kAxis[k] + " is " + str(r.org[k]));
            if (!std::isfinite(r.dir[k])) refuse(ray + "direction d" + kAxis[k] + " is " + str(r.dir[k]));
            // A subnormal component's reciprocal overflows, and the box test could then miss a
            // box the ray meets far away.
            if (r.dir[k] != 0.0f && std::fpclassify(r.dir[k]) == FP_SUBNORMAL)
                refuse(ray + "direction d" + kAxis[k] + " is " + str(r.dir[k]) +
                     ", a subnormal float: give 0 or at least 1.2e-38 in magnitude");
        }
        if (r.dir.x == 0.0f && r.dir.y == 0.0f && r.dir.z == 0.0f) refuse(ray + "direction is zero");
        // The triangle test shears by the direction over its largest component (TriangleRay,
        // intersect.h), and the box test divides by each component: both are exact to a relative
        // rounding only while those quotients are normal floats. A component far smaller than
        // the largest would shear as zero, and the triangle test would see another ray than the
        // box test does.
        const float largest = std::max({std::fabs(r.dir.x), std::fabs(r.dir.y), std::fabs(r.dir.z)});
        if (largest > kMaxDirection)
            refuse(ray + "direction has a component of magnitude " + str(largest) + ", beyond " + str(kMaxDirection) +
                 " (normalise the direction)");
        for (int k = 0; k < 3; ++k)
            if (r.dir[k] != 0.0f && !far_enough_apart(std::fabs(r.dir[k]), largest))
                refuse(ray + "direction d" + kAxis[k] + " is " + str(r.dir[k]) + ", too small against the largest component (" +
                     str(largest) + ") for float: give 0 or at least " +
                     str(largest * std::numeric_limits<float>::min()));
        if (!std::isfinite(r.tmin)) refuse(ray + "tmin is " + str(r.tmin));
        if (std::isnan(r.tmax)) refuse(ray + "tmax is nan");
        if (r.tmin > r.tmax) refuse(ray + "tmin (" + str(r.tmin) + ") > tmax (" + str(r.tmax) + ")");
    }
}

}  // namespace bvhlab
