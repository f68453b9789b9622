// Influence areas: declared ray distributions over a convex volume, and the exact probability
// that one of their rays meets a box.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#if defined(__SSE__)
#include <immintrin.h>
#endif

#include "bvhlab/errors.h"
#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"
#include "bvhlab/polygon.h"

namespace bvhlab {

// Double-precision vector for the measurements: probabilities are sums of many small areas.
struct DVec3 {
    double x = 0, y = 0, z = 0;
    [[nodiscard]] double operator[](int k) const { return k == 0 ? x : (k == 1 ? y : z); }
};
[[nodiscard]] inline DVec3 d3(const Vec3& v) { return {v.x, v.y, v.z}; }
[[nodiscard]] inline DVec3 operator+(DVec3 a, DVec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
[[nodiscard]] inline DVec3 operator-(DVec3 a, DVec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
[[nodiscard]] inline DVec3 operator*(DVec3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
[[nodiscard]] inline double dot(DVec3 a, DVec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
[[nodiscard]] inline DVec3 cross(DVec3 a, DVec3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
[[nodiscard]] inline double norm(DVec3 a) { return std::sqrt(dot(a, a)); }

// A half-space {p : normal . p <= offset}.
struct HalfSpace {
    DVec3 normal;
    double offset = 0;
};

// A volume's six planes side by side, for the tests every ray of a scene's batch takes
// (`contains`, Scene's plan): lanes 0-5 hold planes()[k], lanes 6 and 7 a plane every point
// passes (normal 0, offset +inf). Four lanes a vector (planes 0-3, then 4-7), the width of
// double vectors that AVX compares natively. Plain arrays, so that no allocator needs to
// honour a vector's alignment.
struct PlaneLanes {
    using D = double __attribute__((vector_size(32)));
    using M = long long __attribute__((vector_size(32)));  // a comparison of two D
    double nx[8], ny[8], nz[8], offset[8];

    // Lanes [4 h, 4 h + 4) of an array.
    [[nodiscard]] static D load(const double* p, int h) {
        D v;
        std::memcpy(&v, p + 4 * h, sizeof v);
        return v;
    }
    [[nodiscard]] static D splat(double x) { return D{x, x, x, x}; }
    // n . v of planes [4 h, 4 h + 4), in HalfSpace's order of terms (x, then y, then z).
    [[nodiscard]] D dot(const Vec3& v, int h) const {
        return load(nx, h) * double(v.x) + load(ny, h) * double(v.y) + load(nz, h) * double(v.z);
    }
    // Whether p lies within `slack` of the inner side of every plane (n . p <= offset + slack;
    // lanes 6 and 7 pass every point the others can pass, a NaN fails them all), and its gaps
    // offset - n . p, planes [4 h, 4 h + 4) in gaps[h].
    [[nodiscard, gnu::always_inline]] bool holds(const Vec3& p, double slack, D (&gaps)[2]) const {
        unsigned in = 0xf;
        for (int h = 0; h < 2; ++h) {
            const D d = dot(p, h), o = load(offset, h);
            in &= bits(d <= o + slack);
            gaps[h] = o - d;
        }
        return in == 0xf;
    }
    // Bit k set where lane k of a comparison is true.
    [[nodiscard]] static unsigned bits(M m) {
#if defined(__AVX__)
        return unsigned(_mm256_movemask_pd(reinterpret_cast<__m256d>(m)));
#else
        return unsigned(m[0] != 0) | unsigned(m[1] != 0) << 1 | unsigned(m[2] != 0) << 2 | unsigned(m[3] != 0) << 3;
#endif
    }
    // The smallest and the largest lane of two vectors.
    [[nodiscard]] static double min(D a, D b) {
        const D m = a < b ? a : b;
        const double lo = m[0] < m[1] ? m[0] : m[1], hi = m[2] < m[3] ? m[2] : m[3];
        return lo < hi ? lo : hi;
    }
    [[nodiscard]] static double max(D a, D b) {
        const D m = a > b ? a : b;
        const double lo = m[0] > m[1] ? m[0] : m[1], hi = m[2] > m[3] ? m[2] : m[3];
        return lo > hi ? lo : hi;
    }
};

// An orthonormal frame: local coordinates of p are ((p - origin) . right, . up, . forward).
struct Frame {
    DVec3 origin, right, up, forward;
    [[nodiscard]] DVec3 local(const DVec3& p) const;
    [[nodiscard]] DVec3 world(const DVec3& local) const;
};

enum class PointDistribution {
    image,        // uniform over the image rectangle at distance 1 (a pinhole camera)
    solid_angle,  // uniform in solid angle over the window
    angles,       // uniform in yaw and pitch (the paper's ray caster)
};
inline constexpr std::array<const char*, 3> kDistributionNames = {"image", "solid_angle", "angles"};

[[nodiscard]] PointDistribution parse_distribution(const std::string& name);  // throws on unknown

// What every area offers the builder and the scene. Window coordinates are the plane area's
// rectangle coordinates, or the point area's image-plane coordinates at distance 1.
class InfluenceArea {
public:
    virtual ~InfluenceArea() = default;

    // P_A(box): the share of the area's ray segments that meet the box, exactly.
    [[nodiscard]] virtual double probability(const Aabb& box) const = 0;
    // The ray direction at p (unit): d, or the direction from the eye.
    [[nodiscard]] virtual Vec3 direction_at(const Vec3& p) const = 0;
    // The window-coordinate polygon of the box's part inside the volume's depth range, and
    // with `culled` also clipped to the window.
    [[nodiscard]] virtual Polygon projected_polygon(const Aabb& box, bool culled) const = 0;
    // The area of a window-coordinate polygon in the measure of the area's rays (1 for the
    // whole window).
    [[nodiscard]] virtual double measure(const Polygon& window_polygon) const = 0;
    // Where a ray of the area crosses the window, in window coordinates: a plane area's ray by
    // its origin, a point area's by its direction (for ordering rays; any ray gives a point).
    [[nodiscard]] virtual Point2 window_point(const Ray& ray) const = 0;
    // The inverse: the area's ray through window point w, its segment cut to the volume as
    // sample_rays cuts it (a plane area's from the rectangle to the depth; a point area's from
    // the near plane to the far plane).
    [[nodiscard]] virtual Ray ray_through(Point2 w) const = 0;

    // A scene's rule of which rays are an area's (Scene::affine_area), in three parts. The
    // alignment of a ray with the area's direction where it starts: direction_at(org) . dir, in
    // double (a ray of length |dir| within an angle a of it has alignment >= cos(a) |dir|); a
    // point area's from the unrounded direction from its eye.
    [[nodiscard]] virtual double alignment(const Ray& ray) const;
    // Whether the ray starts at the area's eye (within `tolerance` on each axis) and points
    // inside the frustum: a point area's ray from its light. A plane area has no eye.
    [[nodiscard]] virtual bool from_eye(const Ray&, double /*tolerance*/) const { return false; }
    // Both: origin in the volume (within `tolerance`) and alignment >= cos_tolerance |dir|, or
    // from the eye. `length` is |dir|.
    [[nodiscard]] bool covers(const Ray& ray, double length, double cos_tolerance, double tolerance) const {
        return (contains(ray.org, tolerance) && alignment(ray) >= cos_tolerance * length) || from_eye(ray, tolerance);
    }

    [[nodiscard]] const Frame& frame() const { return frame_; }
    [[nodiscard]] const std::array<DVec3, 8>& corners() const { return corners_; }
    [[nodiscard]] const std::array<HalfSpace, 6>& planes() const { return planes_; }
    [[nodiscard]] const PlaneLanes& plane_lanes() const { return plane_lanes_; }
    [[nodiscard]] const Aabb& bounds() const { return bounds_; }
    // Half extents of the window rectangle, centred on 0.
    [[nodiscard]] double half_width() const { return half_w_; }
    [[nodiscard]] double half_height() const { return half_h_; }

    // Is p in the closed volume (or within `slack` of each of its planes)?
    [[nodiscard]] bool contains(const Vec3& p, double slack = 0) const {
        PlaneLanes::D gaps[2];
        return plane_lanes_.holds(p, slack, gaps);
    }
    // How much two boxes' projections overlap: |pi(a) n pi(b)| / |pi(a) u pi(b)| in the window
    // plane (0 when both are empty), with `culled` after clipping both to the window.
    [[nodiscard]] double overlap(const Aabb& a, const Aabb& b, bool culled) const;
    // Separating-axis tests: does the triangle, or the box, meet the closed volume? Touching
    // counts; with `slack`, so does passing within that distance of the volume.
    [[nodiscard]] bool meets(const Triangle& tri, double slack = 0) const;
    [[nodiscard]] bool meets(const Aabb& box) const;
    // Where a box lies: inside the volume, outside it (proved by one of the volume's planes),
    // or neither (it straddles the boundary, or one plane cannot tell).
    enum class Placement { inside, outside, straddling };
    [[nodiscard]] Placement place(const Aabb& box) const;
    // As `place`, but `inside` only with a margin, so that every point of the box passes
    // `contains` despite rounding.
    [[nodiscard]] Placement place_strictly(const Aabb& box) const;

protected:
    // Fills corners, planes, bounds and edge directions from the frame and the extents.
    void finish_volume(std::array<DVec3, 8> corners, std::array<HalfSpace, 6> planes,
                       std::array<DVec3, 6> edge_directions, int edge_direction_count);
    // The vertices of the box clipped to z_lo <= z <= z_hi in local coordinates (corners kept,
    // edges cut), projected to the window: (x, y), or (x / z, y / z) when `perspective`.
    [[nodiscard]] Polygon clipped_projection(const Aabb& box, double z_lo, double z_hi, bool perspective) const;
    // The measure of the part of `hull` (a projected_polygon, not culled) inside the window,
    // in [0, 1]. A hull that covers the whole window is 1 without clipping: clipping a polygon
    // far larger than the window (or a window far smaller than the polygon) loses every digit.
    [[nodiscard]] double window_share(const Polygon& hull) const;

    Frame frame_;
    double half_w_ = 0, half_h_ = 0;
    std::array<DVec3, 8> corners_{};
    std::array<HalfSpace, 6> planes_{};
    PlaneLanes plane_lanes_{};
    std::array<DVec3, 6> edges_{};
    int edge_count_ = 0;
    Aabb bounds_;
};

// Parallel rays: they start uniformly on the rectangle (centre, size) perpendicular to the
// direction and travel along it to the depth. The volume is the swept box (an OBB).
class PlaneArea final : public InfluenceArea {
public:
    PlaneArea(Vec3 center, Vec3 direction, float width, float height, float depth, Vec3 up = {0, 1, 0});

    [[nodiscard]] double probability(const Aabb& box) const override;
    [[nodiscard]] Vec3 direction_at(const Vec3&) const override { return direction_; }
    // InfluenceArea::alignment's arithmetic, without its call of direction_at.
    [[nodiscard]] double alignment(const Ray& ray) const override {
        return double(direction_.x) * ray.dir.x + double(direction_.y) * ray.dir.y + double(direction_.z) * ray.dir.z;
    }
    [[nodiscard]] Polygon projected_polygon(const Aabb& box, bool culled) const override;
    [[nodiscard]] double measure(const Polygon& window_polygon) const override;
    [[nodiscard]] Point2 window_point(const Ray& ray) const override {
        const DVec3 q = d3(ray.org) - frame_.origin;
        return {dot(q, frame_.right), dot(q, frame_.up)};  // Frame::local's x and y
    }
    [[nodiscard]] Ray ray_through(Point2 w) const override;
    [[nodiscard]] double depth() const { return depth_; }

private:
    Vec3 direction_;
    double depth_;
};

// Radial rays from an eye through a window at distance 1, cut to [near, far] along the
// forward axis. The volume is the frustum; for `angles` it is the frustum that bounds the
// yaw/pitch ranges (its vertical half-size is tan(v/2) / cos(h/2)).
class PointArea final : public InfluenceArea {
public:
    PointArea(Vec3 eye, Vec3 direction, float fov_h_deg, float fov_v_deg, float near, float far, Vec3 up = {0, 1, 0},
              PointDistribution distribution = PointDistribution::image);

    [[nodiscard]] double probability(const Aabb& box) const override;
    [[nodiscard]] Vec3 direction_at(const Vec3& p) const override;
    [[nodiscard]] Polygon projected_polygon(const Aabb& box, bool culled) const override;
    [[nodiscard]] double measure(const Polygon& window_polygon) const override;
    [[nodiscard]] Point2 window_point(const Ray& ray) const override {
        const DVec3 d = d3(ray.dir);
        const double z = dot(d, frame_.forward);
        if (!(z > 0)) return {0, 0};  // not toward the window
        return {dot(d, frame_.right) / z, dot(d, frame_.up) / z};
    }
    [[nodiscard]] Ray ray_through(Point2 w) const override;
    // Inline: a scene's first pass asks it of every ray.
    [[nodiscard]] bool from_eye(const Ray& ray, double tolerance) const override {
        if (std::fabs(ray.org.x - frame_.origin.x) > tolerance || std::fabs(ray.org.y - frame_.origin.y) > tolerance ||
            std::fabs(ray.org.z - frame_.origin.z) > tolerance)
            return false;
        const DVec3 d = d3(ray.dir);
        const double z = dot(frame_.forward, d);
        return z > 0 && std::fabs(dot(frame_.right, d)) <= half_w_ * z && std::fabs(dot(frame_.up, d)) <= half_h_ * z;
    }
    // (org - eye) . dir / |org - eye| in double, without rounding the unit vector to float.
    [[nodiscard]] double alignment(const Ray& ray) const override {
        const DVec3 w = d3(ray.org) - frame_.origin, d = d3(ray.dir);
        const double n = norm(w);
        return n > 0 ? dot(w, d) / n : dot(frame_.forward, d);
    }
    [[nodiscard]] PointDistribution distribution() const { return distribution_; }
    [[nodiscard]] double near() const { return near_; }
    [[nodiscard]] double far() const { return far_; }
    [[nodiscard]] double fov_h() const { return fov_h_; }  // radians
    [[nodiscard]] double fov_v() const { return fov_v_; }

private:
    [[nodiscard]] double solid_angle(const Polygon& poly) const;
    [[nodiscard]] double angle_measure(const Polygon& poly) const;
    [[nodiscard]] double silhouette(const Aabb& box) const;  // measure of a box inside the volume

    PointDistribution distribution_;
    double fov_h_, fov_v_, near_, far_;
    double window_measure_ = 1;  // solid angle of the window, for `solid_angle`
};

// For each ray, the first of `areas` that covers it (InfluenceArea::covers, the length in
// double), as its index, or -1: how a batch's rays are assigned to areas fitted to them. In
// parallel (threads <= 0: all cores).
void first_covering(std::span<const InfluenceArea* const> areas, std::span<const Ray> rays, double cos_tolerance,
                    double tolerance, std::span<std::int32_t> out, int threads = 0);

}  // namespace bvhlab
