// Rays traced together, one SIMD lane each: the box test of one child for all of them and the
// triangle test of one triangle for all of them. Each lane performs the single-ray tests'
// float operations in their order (BoxRay and WideBoxRay, TriangleRay and PacketRay in
// intersect.h and triangle_packet.h), so each lane's answer is the single ray's to the bit:
// a packet meets exactly the boxes and triangles its rays meet alone.
//
// A packet's rays share one direction (to the bit: a plane area's rays, an orthographic
// camera's, sun rays) and start at tmin >= 0, so that every lane has the same reciprocals, near
// planes and triangle test axes, and the packet's bounds are those of its origins alone.
// (Packets of rays from one origin in different directions, a point area's, were measured
// slower than the same rays one by one: docs/coherent.md.)
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"
#include "bvhlab/lanes.h"
#include "bvhlab/triangle_packet.h"

namespace bvhlab {

struct RayPacket {
    static constexpr int kLanes = 8;
    using F = Lanes<kLanes>::F;
    using I = Lanes<kLanes>::I;

    // BoxRay's data, lane by lane.
    F org[3], inv_dir[3], inv_dir_far[3];
    int near_row[3];  // as WideBoxRay::near_row, the same for every lane
    // TriangleRay's data, lane by lane (the axis order kx, ky, kz is every lane's).
    int kx = 0, ky = 1, kz = 2;
    F ox, oy, oz, sx, sy, sz;
    F tmin;
    unsigned used = 0;  // the lanes that hold a ray
    // The lanes' bounds: each axis's origins, the least tmin; the shared reciprocals.
    float org_lo[3], org_hi[3], inv[3], inv_far[3], tmin_lo;

    // Whether ray b can join the packet of ray a: the same direction to the bit, and tmin >= 0
    // for both (TriangleRay's and BoxRay's `behind` false).
    [[nodiscard]] static bool joins(const Ray& a, const Ray& b) {
        return a.tmin >= 0 && b.tmin >= 0 && std::memcmp(&a.dir, &b.dir, sizeof(Vec3)) == 0;
    }
    // Whether b joins a's packet with its origin within `spread` of a's on every axis: the first
    // step of TriangleBvh::packet_end, which batches take inline.
    [[nodiscard]] static bool next_to(const Ray& a, const Ray& b, float spread) {
        return joins(a, b) && std::fabs(b.org.x - a.org.x) <= spread && std::fabs(b.org.y - a.org.y) <= spread &&
               std::fabs(b.org.z - a.org.z) <= spread;
    }

    // The packet of rays[0, count) (count <= kLanes, each joining the first's). Lanes past count
    // are copies of the first ray, unused.
    RayPacket(const Ray* rays, int count) {
        // The rays' eight floats (origin, tmin, direction, tmax) as rows, transposed into
        // columns: column c holds float c of every lane.
        F row[kLanes];
        for (int i = 0; i < kLanes; ++i) std::memcpy(&row[i], &rays[i < count ? i : 0], sizeof(F));
        F col[kLanes];
        transpose(row, col);
        used = (1u << count) - 1;
        tmin = col[3];
        F dir[3];
        for (int k = 0; k < 3; ++k) {
            org[k] = col[k];
            dir[k] = col[4 + k];
            // BoxRay: 1 / d and its widened copy, lane by lane the same divisions.
            inv_dir[k] = splat<kLanes>(1.0f) / dir[k];
            inv_dir_far[k] = inv_dir[k] * splat<kLanes>(BoxRay::kWiden);
            near_row[k] = 2 * k + int(std::signbit(rays[0].dir[k]));
        }
        tmin_lo = smallest(tmin);
        for (int k = 0; k < 3; ++k) {
            org_lo[k] = smallest(org[k]);
            org_hi[k] = largest(org[k]);
            inv[k] = inv_dir[k][0];
            inv_far[k] = inv_dir_far[k][0];
        }
        // TriangleRay's axis order and shear.
        const Vec3 a{std::fabs(rays[0].dir.x), std::fabs(rays[0].dir.y), std::fabs(rays[0].dir.z)};
        kz = a.x >= a.y && a.x >= a.z ? 0 : (a.y >= a.z ? 1 : 2);
        kx = (kz + 1) % 3;
        ky = (kx + 1) % 3;
        if (rays[0].dir[kz] < 0.0f) std::swap(kx, ky);
        ox = org[kx];
        oy = org[ky];
        oz = org[kz];
        sz = inv_dir[kz];
        sx = dir[kx] * sz;
        sy = dir[ky] * sz;
    }

    // The lanes whose segment [tmin, far] (far: per lane, a far distance already, and finite)
    // meets child c of a node with `bounds` (WideNode::bounds, N slots a row), with their entry
    // distances: WideBoxRay::meet for one box and many rays.
    template <int N>
    [[nodiscard, gnu::always_inline]] unsigned meet(const float (&bounds)[6][N], int c, F far, F& t_enter) const {
        F t0 = tmin, t1 = far;
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) {
            const F tn = (splat<kLanes>(bounds[near_row[k]][c]) - org[k]) * inv_dir[k];
            const F tf = (splat<kLanes>(bounds[near_row[k] ^ 1][c]) - org[k]) * inv_dir_far[k];
            t0 = tn > t0 ? tn : t0;  // a NaN tn keeps t0
            t1 = tf < t1 ? tf : t1;  // a NaN tf keeps t1
        }
        t_enter = t0;
        return mask_bits<kLanes>(t0 <= t1);
    }

    // The children of a node (bounds: WideNode::bounds) that some lane's `meet` may meet: a
    // test of all N children at once on the lanes' bounds (interval arithmetic), for segments
    // from tmin_lo to `far_hi` (at least every lane's far end). Rounding is monotone, so
    // fl(plane - org) over the lanes lies between its values at org_hi and org_lo, and so does
    // its product with the shared reciprocal: the bounds hold every lane's rounded distances.
    // A NaN bound (0 times an infinite reciprocal, where a lane's NaN drops the axis) bounds
    // nothing.
    template <int N>
    [[nodiscard, gnu::always_inline]] unsigned candidates(const float (&bounds)[6][N], float far_hi) const {
        using G = typename Lanes<N>::F;
        G t0 = splat<N>(tmin_lo), t1 = splat<N>(far_hi);
        const G minus_inf = splat<N>(-kInf), plus_inf = splat<N>(kInf);
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) {
            const bool negative = near_row[k] & 1;
            // The near plane's distance is least at the origin farthest along the reciprocal's
            // sign; the far plane's greatest at the nearest.
            const G near_gap = load_lanes<N>(bounds[near_row[k]]) - splat<N>(negative ? org_lo[k] : org_hi[k]);
            const G far_gap = load_lanes<N>(bounds[near_row[k] ^ 1]) - splat<N>(negative ? org_hi[k] : org_lo[k]);
            G tn = near_gap * splat<N>(inv[k]);
            G tf = far_gap * splat<N>(inv_far[k]);
            tn = tn == tn ? tn : minus_inf;
            tf = tf == tf ? tf : plus_inf;
            t0 = lane_max(t0, tn);
            t1 = lane_min(t1, tf);
        }
        return mask_bits<N>(t0 <= t1);
    }

    // An 8 by 8 transpose: out[c][i] = in[i][c].
    static void transpose(const F (&in)[kLanes], F (&out)[kLanes]) {
        // Pairs of rows interleaved, then pairs of pairs, then the halves joined.
        F a[8], b[8];
        for (int i = 0; i < 8; i += 2) {
            a[i] = __builtin_shufflevector(in[i], in[i + 1], 0, 8, 1, 9, 4, 12, 5, 13);
            a[i + 1] = __builtin_shufflevector(in[i], in[i + 1], 2, 10, 3, 11, 6, 14, 7, 15);
        }
        for (int i = 0; i < 8; i += 4)
            for (int j = 0; j < 2; ++j) {
                b[i + j] = __builtin_shufflevector(a[i + j], a[i + j + 2], 0, 1, 8, 9, 4, 5, 12, 13);
                b[i + j + 2] = __builtin_shufflevector(a[i + j], a[i + j + 2], 2, 3, 10, 11, 6, 7, 14, 15);
            }
        // b[j] holds columns (c, c + 4) of rows 0-3 and b[j + 4] of rows 4-7, c = 0, 2, 1, 3.
        constexpr int column[4] = {0, 2, 1, 3};
        for (int j = 0; j < 4; ++j) {
            out[column[j]] = __builtin_shufflevector(b[j], b[j + 4], 0, 1, 2, 3, 8, 9, 10, 11);
            out[column[j] + 4] = __builtin_shufflevector(b[j], b[j + 4], 4, 5, 6, 7, 12, 13, 14, 15);
        }
    }

    // The smallest and the largest lane.
    [[nodiscard]] static float smallest(F v) {
        const F a = lane_min(v, F(__builtin_shufflevector(v, v, 4, 5, 6, 7, 0, 1, 2, 3)));
        const F b = lane_min(a, F(__builtin_shufflevector(a, a, 2, 3, 0, 1, 6, 7, 4, 5)));
        return lane_min(b, F(__builtin_shufflevector(b, b, 1, 0, 3, 2, 5, 4, 7, 6)))[0];
    }
    [[nodiscard]] static float largest(F v) {
        const F a = lane_max(v, F(__builtin_shufflevector(v, v, 4, 5, 6, 7, 0, 1, 2, 3)));
        const F b = lane_max(a, F(__builtin_shufflevector(a, a, 2, 3, 0, 1, 6, 7, 4, 5)));
        return lane_max(b, F(__builtin_shufflevector(b, b, 1, 0, 3, 2, 5, 4, 7, 6)))[0];
    }

    // The segments' far ends as the box tests take them, from each lane's tmax.
    [[nodiscard]] static F far_ends(F tmax) {
        return WideBoxRay<kLanes>::finite_far(BoxRay::far_distances(tmax));
    }

    struct Result {
        unsigned hits;    // lanes hit inside [tmin, tmax], with t, u, v below
        unsigned scalar;  // lanes the scalar test must decide (its double path, or a far-off hit)
        F t, u, v;
    };

    // Lane `j` of triangle packet `p` against every lane's ray, on [tmin, tmax]: the test of
    // PacketRay (watertight_lanes) with the roles of lanes exchanged.
    [[nodiscard, gnu::always_inline]] Result intersect(const TrianglePacket& p, int j, F tmax) const {
        const auto vertex = [&](int i, int axis) { return splat<kLanes>(p.v[i][axis][j]); };
        const WatertightLanes<kLanes> w = watertight_lanes<kLanes>(vertex, kx, ky, kz, ox, oy, oz, sx, sy, sz, tmin, tmax);
        Result r{mask_bits<kLanes>(w.inside), mask_bits<kLanes>(w.unsure), w.t, w.u, w.v};
        if (r.hits != 0) {
            const unsigned far_off = r.hits & ~reaches(p, j, r.t);
            r.hits &= ~far_off;
            r.scalar |= far_off;
        }
        return r;
    }

private:
    // PacketRay::reaches for one triangle and many rays: the box test on the triangle's own box
    // for each lane's segment [tmin, t].
    [[nodiscard, gnu::always_inline]] unsigned reaches(const TrianglePacket& p, int j, F t) const {
        float lo[3], hi[3];
        for (int k = 0; k < 3; ++k) {
            const float a = p.v[0][k][j], b = p.v[1][k][j], c = p.v[2][k][j];
            const float ab_lo = a < b ? a : b, ab_hi = a > b ? a : b;  // lane_min and lane_max's choices
            lo[k] = ab_lo < c ? ab_lo : c;
            hi[k] = ab_hi > c ? ab_hi : c;
        }
        const float box[6] = {lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]};
        F t0 = tmin, t1 = far_ends(t);
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) {
            const F tn = (splat<kLanes>(box[near_row[k]]) - org[k]) * inv_dir[k];
            const F tf = (splat<kLanes>(box[near_row[k] ^ 1]) - org[k]) * inv_dir_far[k];
            t0 = tn > t0 ? tn : t0;
            t1 = tf < t1 ? tf : t1;
        }
        return mask_bits<kLanes>(t0 <= t1);
    }
};

}  // namespace bvhlab
