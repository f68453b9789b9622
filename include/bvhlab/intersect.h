// Ray-box and ray-triangle tests. Both are exact in the sense that matters for a BVH: the box
// test never reports a miss for a box the ray meets (conservative rounding), and the triangle
// test never lets a ray slip between two triangles that share an edge (watertight).
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <utility>

#include "bvhlab/geometry.h"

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
        float t0 = tmin, t1 = far_distance(tmax);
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
};

// Per-ray data for the watertight ray-triangle test of Woop, Benthin and Wald, "Watertight
// Ray/Triangle Intersection" (JCGT 2013): shear the triangle into the ray's space, where the
// ray runs along +z through the origin, and read the hit from three 2D edge functions.
struct TriangleRay {
    int kx, ky, kz;
    float ox, oy, oz;  // the origin's coordinates kx, ky, kz
    float sx, sy, sz;

    explicit TriangleRay(const Ray& ray) {
        const Vec3 a{std::fabs(ray.dir.x), std::fabs(ray.dir.y), std::fabs(ray.dir.z)};
        kz = a.x >= a.y && a.x >= a.z ? 0 : (a.y >= a.z ? 1 : 2);
        kx = (kz + 1) % 3;
        ky = (kx + 1) % 3;
        if (ray.dir[kz] < 0.0f) std::swap(kx, ky);  // keep the winding
        ox = ray.org[kx];
        oy = ray.org[ky];
        oz = ray.org[kz];
        sz = 1.0f / ray.dir[kz];
        sx = ray.dir[kx] * sz;
        sy = ray.dir[ky] * sz;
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
    // lane by lane (triangle_packet.h), so both give the same answer to the bit. Otherwise
    // the edge functions are taken from `edge` and the hit is finished in double.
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
                t = th;
                u = fv * inv_det;
                v = fw * inv_det;
                return true;
            }
        }
        const double eu = edge(cx, cy, bx, by);
        const double ev = edge(ax, ay, cx, cy);
        const double ew = edge(bx, by, ax, ay);
        if ((eu < 0 || ev < 0 || ew < 0) && (eu > 0 || ev > 0 || ew > 0)) return false;
        const double det = eu + ev + ew;
        if (det == 0) return false;
        const double scaled_t = eu * (sz * az) + ev * (sz * bz) + ew * (sz * cz);
        const double inv_det = 1.0 / det;
        const auto th = float(scaled_t * inv_det);
        if (!(th >= tmin && th <= tmax && th < kInf)) return false;
        t = th;
        u = float(ev * inv_det);
        v = float(ew * inv_det);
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
