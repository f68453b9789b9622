// Four triangles stored per coordinate, for the leaves of wide trees, and the watertight test
// of TriangleRay (intersect.h) for many lanes at once (watertight_lanes: four triangles and one
// ray here, one triangle and eight rays in ray_packet.h). Each lane performs the scalar test's
// float path, operation for operation, so where that path applies (all three edge functions
// finite and nonzero, a finite determinant) a lane's answer is the scalar test's to the bit.
// Edge functions of opposite signs are a miss for both; the few lanes left are handed to the
// scalar test.
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <type_traits>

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

// TriangleRay's float path, lane by lane, for N lanes of triangles (one ray: PacketRay) or of
// rays (one triangle: RayPacket, ray_packet.h), in two steps: the edge functions, which decide
// most misses (watertight_edges), and the determinant and distance of the lanes left
// (watertight_finish); watertight_lanes is both. vertex(i, axis) gives coordinate `axis` of
// vertex i as lanes, and the ray's origin (its coordinates kx, ky, kz) and shear are lanes.
template <int N>
struct WatertightEdges {
    using F = typename Lanes<N>::F;
    using I = typename Lanes<N>::I;
    F az, bz, cz;  // the vertices' z in the ray's space, before the shear's scale sz
    F fu, fv, fw;  // the edge functions
    I outside;     // two edge functions of opposite signs: a miss
};

template <int N>
struct WatertightLanes {
    using F = typename Lanes<N>::F;
    using I = typename Lanes<N>::I;
    I inside;  // hit inside [tmin, tmax], finished in float (`reaches` not yet asked)
    I unsure;  // not outside, but an edge function zero or the determinant not finite
    F t, u, v;
};

template <int N, class Vertex>
[[nodiscard, gnu::always_inline]] inline WatertightEdges<N> watertight_edges(
    const Vertex& vertex, int kx, int ky, int kz, typename Lanes<N>::F ox, typename Lanes<N>::F oy,
    typename Lanes<N>::F oz, typename Lanes<N>::F sx, typename Lanes<N>::F sy) {
    using F = typename Lanes<N>::F;
    using I = typename Lanes<N>::I;
    // TriangleRay::shear, lane by lane: a - s z rounded once.
    const auto shear = [](F a, F s, F z) {
#if defined(__FMA__)
        if constexpr (N == 4) return F(_mm_fnmadd_ps(__m128(s), __m128(z), __m128(a)));
        else return F(_mm256_fnmadd_ps(__m256(s), __m256(z), __m256(a)));
#else
        using D4 = double __attribute__((vector_size(32)));
        using D8 = double __attribute__((vector_size(64)));
        using D = std::conditional_t<N == 4, D4, D8>;
        const D d = __builtin_convertvector(a, D) - __builtin_convertvector(s, D) * __builtin_convertvector(z, D);
        return __builtin_convertvector(d, F);
#endif
    };
    WatertightEdges<N> e;
    e.az = vertex(0, kz) - oz, e.bz = vertex(1, kz) - oz, e.cz = vertex(2, kz) - oz;
    const F ax = shear(vertex(0, kx) - ox, sx, e.az), ay = shear(vertex(0, ky) - oy, sy, e.az);
    const F bx = shear(vertex(1, kx) - ox, sx, e.bz), by = shear(vertex(1, ky) - oy, sy, e.bz);
    const F cx = shear(vertex(2, kx) - ox, sx, e.cz), cy = shear(vertex(2, ky) - oy, sy, e.cz);
    e.fu = cx * by - cy * bx, e.fv = ax * cy - ay * cx, e.fw = bx * ay - by * ax;
    const F zero = splat<N>(0.0f);
    // Two edge functions of opposite signs put the ray outside, whatever the third: the sign
    // of a float edge function that is neither zero nor NaN is its exact sign (rounding is
    // monotone), so the scalar test, in float or in double, decides the same miss.
    const I negative = (e.fu < zero) | (e.fv < zero) | (e.fw < zero);
    const I positive = (e.fu > zero) | (e.fv > zero) | (e.fw > zero);
    e.outside = negative & positive;
    return e;
}

template <int N>
[[nodiscard, gnu::always_inline]] inline WatertightLanes<N> watertight_finish(const WatertightEdges<N>& e,
                                                                             typename Lanes<N>::F sz,
                                                                             typename Lanes<N>::F tmin,
                                                                             typename Lanes<N>::F tmax) {
    using F = typename Lanes<N>::F;
    using I = typename Lanes<N>::I;
    const F inf = splat<N>(kInf), zero = splat<N>(0.0f);
    const F det = (e.fu + e.fv) + e.fw;
    // Otherwise the float path is the scalar test's where no edge function is zero and the
    // determinant is finite, which it is only where all three are.
    const I sure = (e.fu != zero) & (e.fv != zero) & (e.fw != zero) & (det < inf) & (det > -inf);
    const F scaled_t = (e.fu * (sz * e.az) + e.fv * (sz * e.bz)) + e.fw * (sz * e.cz);
    const F inv_det = splat<N>(1.0f) / det;
    WatertightLanes<N> r;
    r.t = scaled_t * inv_det;
    r.u = e.fv * inv_det;
    r.v = e.fw * inv_det;
    const I in_range = (r.t >= tmin) & (r.t <= tmax) & (r.t < inf);
    r.inside = ~e.outside & sure & in_range;
    r.unsure = ~e.outside & ~sure;
    return r;
}

template <int N, class Vertex>
[[nodiscard, gnu::always_inline]] inline WatertightLanes<N> watertight_lanes(
    const Vertex& vertex, int kx, int ky, int kz, typename Lanes<N>::F ox, typename Lanes<N>::F oy,
    typename Lanes<N>::F oz, typename Lanes<N>::F sx, typename Lanes<N>::F sy, typename Lanes<N>::F sz,
    typename Lanes<N>::F tmin, typename Lanes<N>::F tmax) {
    return watertight_finish<N>(watertight_edges<N>(vertex, kx, ky, kz, ox, oy, oz, sx, sy), sz, tmin, tmax);
}

struct PacketRay {
    using F = Lanes<4>::F;
    using I = Lanes<4>::I;
    int kx, ky, kz;
    F ox, oy, oz, sx, sy, sz;

    explicit PacketRay(const TriangleRay& r)
        : kx(r.kx), ky(r.ky), kz(r.kz), ox(splat<4>(r.ox)), oy(splat<4>(r.oy)), oz(splat<4>(r.oz)),
          sx(splat<4>(r.sx)), sy(splat<4>(r.sy)), sz(splat<4>(r.sz)) {}

    struct Result {
        unsigned hits;    // lanes hit inside [tmin, tmax], with t, u, v below
        unsigned scalar;  // lanes the scalar test must decide (its double path)
        F t, u, v;
    };

    // The packet against the ray `r` this was made of.
    [[nodiscard, gnu::always_inline]] Result intersect(const TrianglePacket& p, const TriangleRay& r, float tmin,
                                                       float tmax) const {
        const auto vertex = [&](int i, int axis) { return load_lanes<4>(p.v[i][axis]); };
        const WatertightEdges<4> e = watertight_edges<4>(vertex, kx, ky, kz, ox, oy, oz, sx, sy);
        I prims;
        std::memcpy(&prims, p.prim, sizeof(prims));
        const I used = prims >= 0;
        // Where the edge functions put every triangle outside (most packets a ray meets), the
        // determinant's division is not waited for.
        if (mask_bits<4>(used & ~e.outside) == 0) return {0, 0, F{}, F{}, F{}};
        const WatertightLanes<4> w = watertight_finish<4>(e, sz, splat<4>(tmin), splat<4>(tmax));
        Result res{0, 0, w.t, w.u, w.v};
        res.hits = mask_bits<4>(used & w.inside);
        res.scalar = mask_bits<4>(used & w.unsure);
        if (res.hits != 0) {
            // A hit that fails TriangleRay::reaches is the scalar test's to settle.
            const unsigned far_off = reaches(p, r, res.hits, tmin, res.t);
            res.hits &= ~far_off;
            res.scalar |= far_off;
        }
        return res;
    }

    // TriangleRay::reaches for each lane of `lanes` (most packets hit in one lane), on the
    // lane's vertices.
    [[nodiscard, gnu::always_inline]] static unsigned reaches(const TrianglePacket& p, const TriangleRay& r,
                                                              unsigned lanes, float tmin, F t) {
        unsigned far_off = 0;
        for (unsigned rest = lanes; rest != 0; rest &= rest - 1) {
            const int j = std::countr_zero(rest);
            const auto vertex = [&](int i) {
                return Lanes<4>::F{p.v[i][0][j], p.v[i][1][j], p.v[i][2][j], 0.0f};
            };
            if (!r.reaches(vertex(0), vertex(1), vertex(2), tmin, t[j])) far_off |= 1u << j;
        }
        return far_off;
    }
};

}  // namespace bvhlab
