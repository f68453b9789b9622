// Four triangles stored per coordinate, for the leaves of wide trees, and a SIMD prefilter for
// the watertight test: it computes the float edge functions of TriangleRay (intersect.h) for
// four triangles at once, with the same operations in the same order, and rejects a lane only
// where the scalar test would reject it too (three nonzero finite edge functions of mixed
// signs). What it does not reject is decided by the scalar test, so every answer is the
// scalar test's, bit for bit.
#pragma once

#include <cmath>
#include <cstdint>

#include "bvhlab/intersect.h"
#include "bvhlab/lanes.h"

namespace bvhlab {

struct alignas(16) TrianglePacket {
    static constexpr int kLanes = 4;
    float v[3][3][kLanes];          // [vertex][axis][lane]
    std::int32_t prim[kLanes];      // the face of each lane; -1 in an unused lane

    [[nodiscard]] Triangle triangle(int lane) const {
        return {{v[0][0][lane], v[0][1][lane], v[0][2][lane]},
                {v[1][0][lane], v[1][1][lane], v[1][2][lane]},
                {v[2][0][lane], v[2][1][lane], v[2][2][lane]}};
    }
};
static_assert(sizeof(TrianglePacket) == 160);

struct PacketRay {
    using F = Lanes<4>::F;
    using I = Lanes<4>::I;
    int kx, ky, kz;
    F ox, oy, oz, sx, sy;

    explicit PacketRay(const TriangleRay& r)
        : kx(r.kx), ky(r.ky), kz(r.kz), ox(splat<4>(r.ox)), oy(splat<4>(r.oy)), oz(splat<4>(r.oz)),
          sx(splat<4>(r.sx)), sy(splat<4>(r.sy)) {}

    // The lanes the scalar test must decide, as bits.
    [[nodiscard]] unsigned candidates(const TrianglePacket& p) const {
        const auto row = [&](int vertex, int axis) { return load_lanes<4>(p.v[vertex][axis]); };
        const F az = row(0, kz) - oz, bz = row(1, kz) - oz, cz = row(2, kz) - oz;
        const F ax = (row(0, kx) - ox) - sx * az, ay = (row(0, ky) - oy) - sy * az;
        const F bx = (row(1, kx) - ox) - sx * bz, by = (row(1, ky) - oy) - sy * bz;
        const F cx = (row(2, kx) - ox) - sx * cz, cy = (row(2, ky) - oy) - sy * cz;
        const F eu = cx * by - cy * bx;  // TriangleRay::edge(cx, cy, bx, by)
        const F ev = ax * cy - ay * cx;  // edge(ax, ay, cx, cy)
        const F ew = bx * ay - by * ax;  // edge(bx, by, ax, ay)
        const F inf = splat<4>(kInf), zero = splat<4>(0.0f);
        const auto finite_nonzero = [&](F e) { return (e != zero) & (e < inf) & (e > -inf); };
        const I sure = finite_nonzero(eu) & finite_nonzero(ev) & finite_nonzero(ew);
        const I negative = (eu < zero) | (ev < zero) | (ew < zero);
        const I positive = (eu > zero) | (ev > zero) | (ew > zero);
        I prims;
        std::memcpy(&prims, p.prim, sizeof(prims));
        const I used = prims >= 0;
        return mask_bits<4>(used & ~(sure & negative & positive));
    }
};

}  // namespace bvhlab
