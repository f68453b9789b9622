// A triangle mesh as the library sees it: a view of vertex and index arrays, checked once.
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <limits>
#include <span>
#include <vector>

#include "bvhlab/errors.h"
#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"
#include "bvhlab/lanes.h"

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
[[nodiscard]] inline bool valid_ray(const Ray& r) {
#if !defined(__AVX__)
    // Without AVX the eight-lane form below took 240 instructions; here are its tests field by field.
    const auto abs = [](float x) { return x < 0.0f ? -x : x; };  // NaN stays NaN
    const float dx = abs(r.dir.x), dy = abs(r.dir.y), dz = abs(r.dir.z);
    const float largest = std::max({dx, dy, dz});
    const auto finite = [&](float x) { return abs(x) <= std::numeric_limits<float>::max(); };
    const auto apart = [&](float a) {
        return (a == 0.0f) | ((a >= std::numeric_limits<float>::min()) & (a * 0x1p126f >= largest));
    };
    return largest > 0 && largest <= kMaxDirection && r.tmin <= r.tmax &&
           (finite(r.org.x) & finite(r.org.y) & finite(r.org.z) & finite(r.tmin)) &
               (apart(dx) & apart(dy) & apart(dz));
#else
    // The ray's eight floats side by side (origin, tmin, direction, tmax): the same tests as
    // lane by lane scalar code (NaNs fail every comparison), in a few vector operations.
    using F = Lanes<8>::F;
    using I = Lanes<8>::I;
    F v;
    std::memcpy(&v, &r, sizeof v);
    const F a = v < 0.0f ? -v : v;  // |v|; NaN stays NaN
    const float largest = std::max({a[4], a[5], a[6]});
    const I finite = a <= std::numeric_limits<float>::max();
    // A direction component is 0, or normal and at least 2^-126 of the largest (as
    // validate_rays tests it).
    const I apart = (a == 0.0f) | ((a >= std::numeric_limits<float>::min()) & (a * 0x1p126f >= largest));
    const unsigned finite_bits = mask_bits<8>(finite), apart_bits = mask_bits<8>(apart);
    return largest > 0 && largest <= kMaxDirection && r.tmin <= r.tmax && (finite_bits & 0x0f) == 0x0f &&
           (apart_bits & 0x70) == 0x70;
#endif
}

}  // namespace bvhlab
