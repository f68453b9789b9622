// A triangle mesh as the library sees it: a view of vertex and index arrays, checked once.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "bvhlab/errors.h"
#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"

namespace bvhlab {

using Face = std::array<std::uint32_t, 3>;

struct Mesh {
    std::span<const Vec3> vertices;
    std::span<const Face> faces;

    // Coordinates beyond this make the cost model's box areas overflow float.
    static constexpr float kMaxCoordinate = 1e18f;

    // Throws MeshError naming the first problem: no faces, a non-finite vertex
    // coordinate or one beyond kMaxCoordinate (vertex index, axis, value), an index out of
    // range (face, corner, value).
    void validate() const;
    [[nodiscard]] Triangle triangle(std::size_t face) const {
        const Face& f = faces[face];
        return {vertices[f[0]], vertices[f[1]], vertices[f[2]]};
    }
};

// A direction's largest component may be at most this (2^126): its reciprocal is a normal float.
inline constexpr float kMaxDirection = 0x1p126f;

// Throws RayError naming the first bad ray (index, field, value): a non-finite
// origin or direction, a subnormal direction component, a zero direction, a direction component
// beyond kMaxDirection or below 2^-126 times the largest, a NaN or infinite tmin, a NaN tmax,
// tmin > tmax.
void validate_rays(std::span<const Ray> rays);
// Would validate_rays accept this ray? A test without branches on each field, for passes that
// look at every ray anyway (validate_rays then names the first bad one).
[[nodiscard]] bool valid_ray(const Ray& ray);

}  // namespace bvhlab
