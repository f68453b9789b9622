#include "bvhlab/mesh.h"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace bvhlab {
namespace {

[[noreturn]] void fail(const std::string& what) { throw std::invalid_argument(what); }

std::string str(float v) {
    std::ostringstream s;
    s << v;
    return s.str();
}

constexpr const char* kAxis[3] = {"x", "y", "z"};

}  // namespace

void Mesh::validate() const {
    if (faces.empty()) fail("mesh has no faces");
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

void validate_rays(std::span<const Ray> rays) {
    for (std::size_t i = 0; i < rays.size(); ++i) {
        const Ray& r = rays[i];
        const std::string ray = "ray " + std::to_string(i) + ": ";
        for (int k = 0; k < 3; ++k) {
            if (!std::isfinite(r.org[k])) fail(ray + "origin o" + kAxis[k] + " is " + str(r.org[k]));
            if (!std::isfinite(r.dir[k])) fail(ray + "direction d" + kAxis[k] + " is " + str(r.dir[k]));
            // A subnormal component's reciprocal overflows, and the box test could then miss a
            // box the ray meets far away.
            if (r.dir[k] != 0.0f && std::fpclassify(r.dir[k]) == FP_SUBNORMAL)
                fail(ray + "direction d" + kAxis[k] + " is " + str(r.dir[k]) +
                     ", a subnormal float: give 0 or at least 1.2e-38 in magnitude");
        }
        if (r.dir.x == 0.0f && r.dir.y == 0.0f && r.dir.z == 0.0f) fail(ray + "direction is zero");
        if (!std::isfinite(r.tmin)) fail(ray + "tmin is " + str(r.tmin));
        if (std::isnan(r.tmax)) fail(ray + "tmax is nan");
        if (r.tmin > r.tmax) fail(ray + "tmin (" + str(r.tmin) + ") > tmax (" + str(r.tmax) + ")");
    }
}

}  // namespace bvhlab
