// Ray-box and ray-triangle tests. Both are exact in the sense that matters for a BVH: the box
// test never reports a miss for a box the ray meets (conservative rounding), and the triangle
// test never lets a ray slip between two triangles that share an edge (watertight).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <utility>

#include "bvhlab/geometry.h"
#include "bvhlab/lanes.h"

namespace bvhlab {

struct Triangle {
    Vec3 v0, v1, v2;

    [[nodiscard]] Aabb bounds() const {
        Aabb b;
        b.extend(v0);
        b.extend(v1);
        b.extend(v2);
        return b;
    }
    // Zero area to the last bit (repeated or exactly collinear vertices): such a triangle
    // bounds nothing a ray can hit, so it is kept out of every structure.
    [[nodiscard]] bool degenerate() const {
        const double ax = double(v1.x) - v0.x, ay = double(v1.y) - v0.y, az = double(v1.z) - v0.z;
        const double bx = double(v2.x) - v0.x, by = double(v2.y) - v0.y, bz = double(v2.z) - v0.z;
        return ay * bz - az * by == 0.0 && az * bx - ax * bz == 0.0 && ax * by - ay * bx == 0.0;
    }
};

// gamma(n) of Pharr, Jakob, Humphreys (pbrt 3, section 3.9): a bound on n rounding errors.
[[nodiscard]] constexpr float gamma(int n) {
    constexpr float eps = std::numeric_limits<float>::epsilon() * 0.5f;
    return (n * eps) / (1 - n * eps);
}

// Per-ray data for the slab test, after Ize, "Robust BVH Ray Traversal" (JCGT 2013): with the
// far distances scaled by 1 + 2 gamma(4) (Ize's 2 gamma(3), plus one rounding for folding the
// factor into the reciprocal) the float test never misses a box the ray meets. A zero direction
// component gives an infinite reciprocal; the NaN of 0 * inf (origin exactly on a slab plane)
// is dropped, so that slab does not limit the interval.
struct BoxRay {
    static constexpr float kWiden = 1.0f + 2.0f * gamma(4);
    static constexpr float kShrink = 1.0f - 2.0f * gamma(4);

    Vec3 org, inv_dir, inv_dir_far;
    int near_index[3];  // index into a node's {lo.x, lo.y, lo.z, -, hi.x, hi.y, hi.z, -}
    int far_index[3];
    // The segment starts behind the origin (tmin < 0), where a box's far distance can be
    // negative: scaling a negative distance by kWiden would move it nearer, not farther, so
    // such rays widen each far distance by its sign (far_distance).
    bool behind;

    explicit BoxRay(const Ray& ray) : org(ray.org), behind(ray.tmin < 0) {
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) {
            inv_dir[k] = 1.0f / ray.dir[k];
            inv_dir_far[k] = inv_dir[k] * kWiden;
            const bool neg = std::signbit(inv_dir[k]);
            near_index[k] = neg ? 4 + k : k;
            far_index[k] = neg ? k : 4 + k;
        }
    }

    // Entry distance of the segment [tmin, tmax] into the box stored as 8 floats (lo, pad, hi,
    // pad), or +inf when the segment misses it. tmax is widened as a far distance is: a box
    // whose rounded entry distance exceeds tmax by rounding alone holds triangles hit at tmax
    // (the nearest hit so far, in closest mode, whose ties must still be found).
    [[nodiscard]] float enter(const float* box, float tmin, float tmax) const {
        return enter_within(box, tmin, far_distance(tmax));
    }
    // The same for a segment whose far end is given as a far distance already (far_distance).
    [[nodiscard]] float enter_within(const float* box, float tmin, float far) const {
        float t0 = tmin, t1 = far;
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) {
            const float tn = (box[near_index[k]] - org[k]) * inv_dir[k];
            const float tf = behind ? far_distance((box[far_index[k]] - org[k]) * inv_dir[k])
                                    : (box[far_index[k]] - org[k]) * inv_dir_far[k];
            t0 = tn > t0 ? tn : t0;  // a NaN tn keeps t0
            t1 = tf < t1 ? tf : t1;  // a NaN tf keeps t1
        }
        return t0 <= t1 ? t0 : kInf;
    }

    // A far distance moved farther by its rounding bound, whatever its sign (NaN stays NaN).
    [[nodiscard]] static float far_distance(float t) { return t > 0 ? t * kWiden : t * kShrink; }
    // The same, lane by lane (V: a Lanes<N>::F).
    template <class V>
    [[nodiscard]] static V far_distances(V t) {
        constexpr int n = sizeof(V) / sizeof(float);
        return t > splat<n>(0.0f) ? t * splat<n>(kWiden) : t * splat<n>(kShrink);
    }
};

// BoxRay for N boxes at once, stored per coordinate, lane for lane the same arithmetic: each
// lane's answer is the one BoxRay::enter gives for that box, to the bit but for the sign of a
// zero distance (which no comparison sees). A distance is computed as (org - plane) * -inv,
// which is (plane - org) * inv exactly (rounding to nearest is symmetric under negation), so
// that the plane is an operand in memory and needs no load of its own.
template <int N>
struct WideBoxRay {
    using F = typename Lanes<N>::F;
    F org[3], neg_inv[3], neg_inv_far[3];  // the origin, -inv_dir and -inv_dir_far, as lanes
    // The byte offsets in a row-major [6][N] array of the boxes' planes (lo x, hi x, lo y, ...)
    // of axis k's near row (2k or 2k + 1) and far row (the other one).
    std::ptrdiff_t near_offset[3], far_offset[3];
    bool behind;  // as BoxRay::behind

    // BoxRay(ray)'s data, as lanes: its divisions and products made once for the three axes,
    // in one vector (lane 3, from tmax, unused).
    explicit WideBoxRay(const Ray& ray) : behind(ray.tmin < 0) {
        using F4 = Lanes<4>::F;
        F4 org4, dir4;
        std::memcpy(&org4, &ray.org, sizeof(org4));
        std::memcpy(&dir4, &ray.dir, sizeof(dir4));
        const F4 inv = splat<4>(1.0f) / dir4, inv_far = inv * splat<4>(BoxRay::kWiden);
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) set_axis(k, org4[k], inv[k], inv_far[k], std::signbit(inv[k]));
    }

    // The lanes whose box the segment from t0 to t1 (per lane; t1 already a far distance, and
    // finite: see `finite_far`) meets, as bits, with the entry distances. `rows` points at the
    // boxes' planes, [6][N] floats (lo x, hi x, lo y, hi y, lo z, hi z).
    [[nodiscard, gnu::always_inline]] unsigned meet(const float* rows, F t0, F t1, F& t_enter) const {
        return meet([&](int k, bool far) { return row_at(rows, far ? far_offset[k] : near_offset[k]); }, t0, t1,
                    t_enter);
    }
    // The same for planes given as lanes: plane(k, far) is axis k's far (or near) plane.
    template <class Plane>
    [[nodiscard, gnu::always_inline]] unsigned meet(const Plane& plane, F t0, F t1, F& t_enter) const {
        // One branch a node, then the three axes in straight-line code (a loop with the branch
        // inside kept the ray's vectors in memory).
        return behind ? meet_axes<true>(plane, t0, t1, t_enter) : meet_axes<false>(plane, t0, t1, t_enter);
    }
    // Whether axis k's near plane is the boxes' upper one (the ray runs towards -k).
    [[nodiscard]] bool negative(int k) const { return near_offset[k] > far_offset[k]; }

private:
    void set_axis(int k, float o, float inv, float inv_far, bool negative) {
        org[k] = splat<N>(o);
        neg_inv[k] = splat<N>(-inv);
        neg_inv_far[k] = splat<N>(-inv_far);
        constexpr auto row = std::ptrdiff_t(N * sizeof(float));
        const std::ptrdiff_t pair = 2 * k * row, upper = -std::ptrdiff_t(negative) & row;
        near_offset[k] = pair + upper;
        far_offset[k] = pair + (row - upper);
    }

    [[nodiscard, gnu::always_inline]] static F row_at(const float* rows, std::ptrdiff_t offset) {
        return load_lanes<N>(reinterpret_cast<const float*>(reinterpret_cast<const char*>(rows) + offset));
    }

    template <bool from_behind, class Plane>
    [[nodiscard, gnu::always_inline]] unsigned meet_axes(const Plane& plane, F t0, F t1, F& t_enter) const {
#pragma GCC unroll 3
        for (int k = 0; k < 3; ++k) {
            const F tn = (org[k] - plane(k, false)) * neg_inv[k];
            const F tf = from_behind ? BoxRay::far_distances((org[k] - plane(k, true)) * neg_inv[k])
                                     : (org[k] - plane(k, true)) * neg_inv_far[k];
            t0 = tn > t0 ? tn : t0;  // a NaN tn keeps t0
            t1 = tf < t1 ? tf : t1;  // a NaN tf keeps t1
        }
        t_enter = t0;
        // As BoxRay::enter, an entry distance of +inf (a reciprocal that overflowed) is a miss:
        // t1 is finite, so such a lane fails t0 <= t1.
        return mask_bits<N>(t0 <= t1);
    }

public:
    // A far distance as `meet` takes it: +inf (an unbounded segment) becomes the largest float,
    // which no finite entry distance exceeds, so that an entry distance of +inf is a miss.
    [[nodiscard]] static float finite_far(float far) { return std::min(far, std::numeric_limits<float>::max()); }
    [[nodiscard]] static F finite_far(F far) { return lane_min(far, splat<N>(std::numeric_limits<float>::max())); }
};

// Per-ray data for the watertight ray-triangle test of Woop, Benthin and Wald, "Watertight
// Ray/Triangle Intersection" (JCGT 2013): shear the triangle into the ray's space, where the
// ray runs along +z through the origin, and read the hit from three 2D edge functions.
struct TriangleRay {
    int kx, ky, kz;
    float ox, oy, oz;  // the origin's coordinates kx, ky, kz
    float sx, sy, sz;
    float dx, dy, dz;  // the direction's coordinates kx, ky, kz
    // BoxRay's data as lanes x, y, z (lane 3's reciprocals NaN: a lane BoxRay ignores), for `reaches`.
    using F4 = Lanes<4>::F;
    using I4 = Lanes<4>::I;
    F4 box_org, box_inv, box_inv_far;
    I4 box_negative;  // all ones on the axes whose near plane is the box's upper one
    bool behind;

    explicit TriangleRay(const Ray& ray) : behind(ray.tmin < 0) {
        // BoxRay's reciprocals, its divisions and products lane by lane, in one vector: the
        // ray's floats from the origin and from the direction (lane 3: tmin, tmax) with lane 3
        // replaced.
        const F4 nan = splat<4>(std::numeric_limits<float>::quiet_NaN());
        F4 org4, dir4;
        std::memcpy(&org4, &ray.org, sizeof(org4));
        std::memcpy(&dir4, &ray.dir, sizeof(dir4));
        box_org = __builtin_shufflevector(org4, F4{}, 0, 1, 2, 4);
        box_inv = splat<4>(1.0f) / F4(__builtin_shufflevector(dir4, nan, 0, 1, 2, 4));
        box_inv_far = box_inv * splat<4>(BoxRay::kWiden);
        I4 bits;  // the reciprocals' sign bits, spread over their lanes (lane 3's NaN is positive)
        std::memcpy(&bits, &box_inv, sizeof(bits));
        box_negative = bits >> 31;
        const Vec3 a{std::fabs(ray.dir.x), std::fabs(ray.dir.y), std::fabs(ray.dir.z)};
        kz = a.x >= a.y && a.x >= a.z ? 0 : (a.y >= a.z ? 1 : 2);
        constexpr int next[3] = {1, 2, 0};
        kx = next[kz];
        ky = next[kx];
        float o[3], d[3];  // read by index (Vec3's operator[] picks by comparisons)
        static_assert(sizeof(Vec3) == sizeof(o));
        std::memcpy(o, &ray.org, sizeof(o));
        std::memcpy(d, &ray.dir, sizeof(d));
        if (d[kz] < 0.0f) std::swap(kx, ky);  // keep the winding
        ox = o[kx];
        oy = o[ky];
        oz = o[kz];
        dx = d[kx];
        dy = d[ky];
        dz = d[kz];
        sz = box_inv[kz];  // 1 / dz, as BoxRay makes it
        sx = dx * sz;
        sy = dy * sz;
    }

    // On a hit inside [tmin, tmax] fills t, u, v and returns true.
    //
    // Watertightness needs every vertex sheared the same way in every triangle and each edge
    // function to change sign exactly when its edge is crossed. The shear is per vertex, and
    // an edge function is a function of its edge alone, antisymmetric in its two vertices (see
    // `edge`), so two triangles that share an edge agree on which side of it a ray passes.
    //
    // Where all three edge functions are finite and nonzero in float (nearly always), the hit
    // is finished in float, by exactly the operations TrianglePacket's SIMD test performs
    // lane by lane (triangle_packet.h), so both give the same answer to the bit. Otherwise,
    // and wherever the float hit fails `reaches`, the distance is found again in double
    // (`settle`).
    [[nodiscard, gnu::always_inline]] bool intersect(const Triangle& tri, float tmin, float tmax, float& t,
                                                     float& u, float& v) const {
        // The vertices' coordinates in the ray's axis order, by index into the 9 floats.
        float p[9];
        static_assert(sizeof(Triangle) == sizeof(p));
        std::memcpy(p, &tri, sizeof(p));
        const float az = p[kz] - oz, bz = p[3 + kz] - oz, cz = p[6 + kz] - oz;
        const float ax = shear(p[kx] - ox, sx, az), ay = shear(p[ky] - oy, sy, az);
        const float bx = shear(p[3 + kx] - ox, sx, bz), by = shear(p[3 + ky] - oy, sy, bz);
        const float cx = shear(p[6 + kx] - ox, sx, cz), cy = shear(p[6 + ky] - oy, sy, cz);
        const float fu = cx * by - cy * bx, fv = ax * cy - ay * cx, fw = bx * ay - by * ax;
        if (sure(fu) && sure(fv) && sure(fw)) [[likely]] {
            if ((fu < 0 || fv < 0 || fw < 0) && (fu > 0 || fv > 0 || fw > 0)) return false;
            const float det = (fu + fv) + fw;
            if (std::isfinite(det)) [[likely]] {
                const float scaled_t = (fu * (sz * az) + fv * (sz * bz)) + fw * (sz * cz);
                const float inv_det = 1.0f / det;
                const float th = scaled_t * inv_det;
                if (!(th >= tmin && th <= tmax && th < kInf)) return false;
                if (reaches(tri, tmin, th)) [[likely]] {
                    t = th;
                    u = fv * inv_det;
                    v = fw * inv_det;
                    return true;
                }
                return settle(tri, tmin, tmax, t, u, v);
            }
        } else {
            const double eu = edge(cx, cy, bx, by);
            const double ev = edge(ax, ay, cx, cy);
            const double ew = edge(bx, by, ax, ay);
            if ((eu < 0 || ev < 0 || ew < 0) && (eu > 0 || ev > 0 || ew > 0)) return false;
        }
        return settle(tri, tmin, tmax, t, u, v);
    }

    // Whether the box test (BoxRay::enter) meets the triangle's own box on the segment
    // [tmin, t]. Every box of a tree that holds the triangle contains that box, and the test is
    // monotone in the box and in the segment's end, so a hit that passes is never culled by a
    // box while the segment reaches it: a tree finds exactly the hits the brute force finds,
    // ties included. A float distance fails only where its rounding is far beyond what the box
    // test allows for (huge slivers seen from nearby; rays almost in a triangle's plane).
    //
    // The three axes are lanes of one vector: lane by lane BoxRay::enter's arithmetic, and the
    // same maximum and minimum over the distances that are not NaN.
    [[nodiscard]] bool reaches(const Triangle& tri, float tmin, float t) const {
        const float* p = &tri.v0.x;
        const F4 a = load_lanes<4>(p), b = load_lanes<4>(p + 3), c5 = load_lanes<4>(p + 5);
        const F4 c = __builtin_shufflevector(c5, c5, 1, 2, 3, 0);  // within the triangle's 9 floats
        return reaches(a, b, c, tmin, t);
    }
    // The same for the triangle of vertices a, b, c (lanes x, y, z; lane 3 is not read).
    [[nodiscard, gnu::always_inline]] bool reaches(F4 a, F4 b, F4 c, float tmin, float t) const {
        const F4 lo = lane_min(lane_min(a, b), c), hi = lane_max(lane_max(a, b), c);
        const F4 near_plane = box_negative ? hi : lo, far_plane = box_negative ? lo : hi;
        F4 tn = (near_plane - box_org) * box_inv;
        F4 tf = behind ? BoxRay::far_distances((far_plane - box_org) * box_inv) : (far_plane - box_org) * box_inv_far;
        tn = tn == tn ? tn : splat<4>(-kInf);
        tf = tf == tf ? tf : splat<4>(kInf);
        const float t0 = std::max(std::max(tmin, tn[0]), std::max(tn[1], tn[2]));
        const float t1 = std::min(std::min(BoxRay::far_distance(t), tf[0]), std::min(tf[1], tf[2]));
        return t0 <= t1;
    }

    // The hit of a triangle whose watertight test the ray's line passes but whose float distance
    // is in doubt (an edge function that rounds to zero or overflows, or a hit that fails
    // `reaches`): the crossing of the line with the triangle's plane, computed again in double
    // from the unrounded direction, held to [tmin, tmax] and to `reaches` (where even double
    // cannot place the hit inside the triangle's box, the answer is a miss). The inside/outside
    // decision stays the float test's, so watertightness is untouched; the barycentric
    // coordinates are clamped into the triangle.
    [[nodiscard, gnu::noinline]] bool settle(const Triangle& tri, float tmin, float tmax, float& t, float& u,
                                             float& v) const {
        float p[9];
        std::memcpy(p, &tri, sizeof(p));
        const double rx = double(dx) / dz, ry = double(dy) / dz;
        double qx[3], qy[3], qz[3];
        for (int i = 0; i < 3; ++i) {
            qz[i] = double(p[3 * i + kz]) - oz;
            qx[i] = (double(p[3 * i + kx]) - ox) - rx * qz[i];
            qy[i] = (double(p[3 * i + ky]) - oy) - ry * qz[i];
        }
        const double eu = qx[2] * qy[1] - qy[2] * qx[1];
        const double ev = qx[0] * qy[2] - qy[0] * qx[2];
        const double ew = qx[1] * qy[0] - qy[1] * qx[0];
        const double det = eu + ev + ew;
        if (!(det != 0 && std::isfinite(det))) return false;
        const auto th = float((eu * qz[0] + ev * qz[1] + ew * qz[2]) / (det * dz));
        if (!(th >= tmin && th <= tmax && th < kInf)) return false;
        if (!reaches(tri, tmin, th)) return false;
        const double bu = std::clamp(ev / det, 0.0, 1.0), bv = std::clamp(ew / det, 0.0, 1.0);
        const double scale = bu + bv > 1 ? 1 / (bu + bv) : 1;
        t = th;
        u = float(bu * scale);
        v = float(bv * scale);
        return true;
    }

    // A vertex coordinate sheared into the ray's space, a - s z, rounded once, so that small
    // triangles far from the origin keep their shape to float precision: a fused multiply-add
    // where the target has one (TrianglePacket uses the same instruction), else in double,
    // where the product of two floats is exact.
    [[nodiscard]] static float shear(float a, float s, float z) {
#if defined(__FMA__)
        return std::fma(-s, z, a);
#else
        return float(double(a) - double(s) * z);
#endif
    }

    // A float edge function whose sign can be trusted: finite and nonzero.
    [[nodiscard]] static bool sure(float e) { return e != 0.0f && std::isfinite(e); }

    // The edge function p x q of two sheared vertices: in float, a difference of two rounded
    // products, which is exactly -edge(q, p) (the library is built with -ffp-contract=off, so
    // no fused multiply-add breaks that symmetry). Where it rounds to zero or overflows, the
    // sign is ambiguous: there it is computed in double, where a product of floats is exact
    // (the approach of pbrt-v4). Either way the value depends on the edge alone.
    [[nodiscard]] static double edge(float px, float py, float qx, float qy) {
        const float e = px * qy - py * qx;
        if (sure(e)) return e;
        return double(px) * qy - double(py) * qx;
    }
};

}  // namespace bvhlab
