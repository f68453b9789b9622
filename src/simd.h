// Four-lane float vectors (GCC/Clang vector extensions, so no intrinsics and no one ISA) and
// the box type the builder bins with.
#pragma once

#include <bit>
#include <cstdint>

#include "bvhlab/geometry.h"

namespace bvhlab {

using V4 = float __attribute__((vector_size(16)));
using I4 = std::int32_t __attribute__((vector_size(16)));

[[nodiscard]] inline V4 v4(const Vec3& p, float w = 0.0f) { return V4{p.x, p.y, p.z, w}; }
// The vector with lane 3 cleared (bitwise, so whatever it held takes part in no arithmetic).
[[nodiscard]] inline V4 xyz(V4 v) { return (V4)((I4)v & I4{-1, -1, -1, 0}); }
[[nodiscard]] inline V4 vmin(V4 a, V4 b) { return a < b ? a : b; }
[[nodiscard]] inline V4 vmax(V4 a, V4 b) { return a > b ? a : b; }
[[nodiscard]] inline std::uint32_t lane_bits(const V4& v, int lane) { return std::bit_cast<std::uint32_t>(v[lane]); }
inline void set_lane_bits(V4& v, int lane, std::uint32_t bits) { v[lane] = std::bit_cast<float>(bits); }

// Lanes 0..2 hold the box; lane 3 is never read as part of it.
struct Box4 {
    V4 lo{kInf, kInf, kInf, kInf};
    V4 hi{-kInf, -kInf, -kInf, -kInf};

    Box4() = default;
    explicit Box4(const Aabb& b) : lo(v4(b.lo)), hi(v4(b.hi)) {}
    Box4(V4 l, V4 h) : lo(l), hi(h) {}
    void extend(const Box4& b) { lo = vmin(lo, b.lo); hi = vmax(hi, b.hi); }
    void extend(const V4& p) { lo = vmin(lo, p); hi = vmax(hi, p); }
    [[nodiscard]] float half_area() const {
        const float ex = hi[0] - lo[0], ey = hi[1] - lo[1], ez = hi[2] - lo[2];
        return ex >= 0.0f ? ex * ey + ey * ez + ez * ex : 0.0f;
    }
};

}  // namespace bvhlab
