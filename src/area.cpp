#include "bvhlab/area.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <string>

#include "bvhlab/mesh.h"
#include "bvhlab/names.h"
#include "parallel.h"

namespace bvhlab {
namespace {

DVec3 abs(DVec3 a) { return {std::fabs(a.x), std::fabs(a.y), std::fabs(a.z)}; }

[[noreturn]] void fail(const std::string& what) { throw AreaError(what); }

std::string str(const Vec3& v) {
    std::ostringstream s;
    s << "(" << v.x << ", " << v.y << ", " << v.z << ")";
    return s.str();
}

void check_finite(const Vec3& v, const char* what) {
    if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
        fail(std::string(what) + " must be finite, got " + str(v));
}

void check_positive(double v, const char* what) {
    if (!(v > 0) || !std::isfinite(v)) {
        std::ostringstream s;
        s << what << " must be positive and finite, got " << v;
        fail(s.str());
    }
}

// The orthonormal frame looking along `direction` with `up` as the vertical hint (another
// axis when `up` is parallel to the direction).
Frame make_frame(const Vec3& origin, const Vec3& direction, const Vec3& up) {
    check_finite(origin, "position");
    check_finite(direction, "direction");
    check_finite(up, "up");
    const DVec3 d = d3(direction);
    if (norm(d) == 0) fail("direction must be non-zero, got " + str(direction));
    Frame f;
    f.origin = d3(origin);
    f.forward = d * (1 / norm(d));
    DVec3 hint = d3(up);
    if (norm(hint) == 0 || norm(cross(hint, f.forward)) < 1e-9 * norm(hint))
        hint = std::fabs(f.forward.x) < 0.9 ? DVec3{1, 0, 0} : DVec3{0, 0, 1};
    const DVec3 r = cross(hint, f.forward);
    f.right = r * (1 / norm(r));
    f.up = cross(f.forward, f.right);
    return f;
}

HalfSpace half_space(DVec3 normal, const DVec3& through) {
    normal = normal * (1 / norm(normal));
    return {normal, dot(normal, through)};
}

DVec3 box_corner(const Aabb& b, int i) {
    return {i & 1 ? b.hi.x : b.lo.x, i & 2 ? b.hi.y : b.lo.y, i & 4 ? b.hi.z : b.lo.z};
}

// Van Oosterom and Strackee (1983): the solid angle of the triangle (a, b, c) seen from 0.
double triangle_solid_angle(const DVec3& a, const DVec3& b, const DVec3& c) {
    const double la = norm(a), lb = norm(b), lc = norm(c);
    const double num = std::fabs(dot(a, cross(b, c)));
    const double den = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
    return 2 * std::atan2(num, den);
}

// Corners of box face (axis, side) in cyclic order.
std::array<int, 4> face(int axis, int side) {
    const int s = side << axis;
    const int a = 1 << ((axis + 1) % 3), b = 1 << ((axis + 2) % 3);
    return {s, s | a, s | a | b, s | b};
}

constexpr std::array<double, 8> kGaussX = {-0.9602898564975363, -0.7966664774136267, -0.5255324099163290,
                                           -0.1834346424956498, 0.1834346424956498,  0.5255324099163290,
                                           0.7966664774136267,  0.9602898564975363};
constexpr std::array<double, 8> kGaussW = {0.1012285362903763, 0.2223810344533745, 0.3137066458778873,
                                           0.3626837833783620, 0.3626837833783620, 0.3137066458778873,
                                           0.2223810344533745, 0.1012285362903763};

}  // namespace

PointDistribution parse_distribution(const std::string& name) {
    return parse_name<PointDistribution, AreaError>(kDistributionNames, name, "distribution");
}

DVec3 Frame::local(const DVec3& p) const {
    const DVec3 q = p - origin;
    return {dot(q, right), dot(q, up), dot(q, forward)};
}

DVec3 Frame::world(const DVec3& l) const { return origin + right * l.x + up * l.y + forward * l.z; }

void InfluenceArea::finish_volume(std::array<DVec3, 8> corners, std::array<HalfSpace, 6> planes,
                                  std::array<DVec3, 6> edges, int edge_count) {
    for (const DVec3& c : corners)
        for (const double x : {c.x, c.y, c.z})
            if (!(std::fabs(x) <= Mesh::kMaxCoordinate)) {  // NaN too
                std::ostringstream s;
                s << "the volume reaches coordinate " << x << ", beyond +-" << Mesh::kMaxCoordinate
                  << ": its projections would overflow";
                fail(s.str());
            }
    corners_ = corners;
    planes_ = planes;
    for (int k = 0; k < 8; ++k) {
        const HalfSpace h = k < 6 ? planes[std::size_t(k)] : HalfSpace{{0, 0, 0}, kInf};
        plane_lanes_.nx[k] = h.normal.x;
        plane_lanes_.ny[k] = h.normal.y;
        plane_lanes_.nz[k] = h.normal.z;
        plane_lanes_.offset[k] = h.offset;
    }
    edges_ = edges;
    edge_count_ = edge_count;
    bounds_ = Aabb{};
    for (const DVec3& c : corners_) {
        bounds_.extend(Vec3{float(std::nextafter(float(c.x), -kInf)), float(std::nextafter(float(c.y), -kInf)),
                            float(std::nextafter(float(c.z), -kInf))});
        bounds_.extend(Vec3{float(std::nextafter(float(c.x), kInf)), float(std::nextafter(float(c.y), kInf)),
                            float(std::nextafter(float(c.z), kInf))});
    }
}

double InfluenceArea::alignment(const Ray& ray) const {
    const Vec3 v = direction_at(ray.org);
    return double(v.x) * ray.dir.x + double(v.y) * ray.dir.y + double(v.z) * ray.dir.z;
}

double InfluenceArea::overlap(const Aabb& a, const Aabb& b, bool culled) const {
    const Polygon pa = projected_polygon(a, culled), pb = projected_polygon(b, culled);
    if (pa.size() < 3 || pb.size() < 3) return 0;
    const double both = std::fabs(area(clip_convex(pa, pb)));
    const double either = std::fabs(area(pa)) + std::fabs(area(pb)) - both;
    return either > 0 ? both / either : 0;
}

InfluenceArea::Placement InfluenceArea::place(const Aabb& box) const {
    if (box.lo.x > bounds_.hi.x || box.lo.y > bounds_.hi.y || box.lo.z > bounds_.hi.z || box.hi.x < bounds_.lo.x ||
        box.hi.y < bounds_.lo.y || box.hi.z < bounds_.lo.z)
        return Placement::outside;
    const DVec3 c = (d3(box.lo) + d3(box.hi)) * 0.5, e = (d3(box.hi) - d3(box.lo)) * 0.5;
    bool inside = true;
    for (const HalfSpace& h : planes_) {
        const double m = dot(h.normal, c), r = dot(abs(h.normal), e);
        if (m - r > h.offset) return Placement::outside;
        inside = inside && m + r <= h.offset;
    }
    return inside ? Placement::inside : Placement::straddling;
}

InfluenceArea::Placement InfluenceArea::place_strictly(const Aabb& box) const {
    const Placement where = place(box);
    if (where != Placement::inside) return where;
    const DVec3 c = (d3(box.lo) + d3(box.hi)) * 0.5, e = (d3(box.hi) - d3(box.lo)) * 0.5;
    for (const HalfSpace& h : planes_) {
        const double m = dot(h.normal, c), r = dot(abs(h.normal), e);
        if (m + r > h.offset - 1e-9 * (std::fabs(h.offset) + std::fabs(m) + r + 1e-30)) return Placement::straddling;
    }
    return Placement::inside;
}

bool InfluenceArea::meets(const Aabb& box) const {
    if (place(box) == Placement::outside) return false;
    const DVec3 c = (d3(box.lo) + d3(box.hi)) * 0.5, e = (d3(box.hi) - d3(box.lo)) * 0.5;
    const DVec3 axes[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    for (const DVec3& a : axes)
        for (int k = 0; k < edge_count_; ++k) {
            const DVec3 axis = cross(a, edges_[k]);
            if (dot(axis, axis) == 0) continue;
            const double m = dot(axis, c), r = dot(abs(axis), e);
            double lo = kInf, hi = -kInf;
            for (const DVec3& p : corners_) {
                lo = std::min(lo, dot(axis, p));
                hi = std::max(hi, dot(axis, p));
            }
            const double slack = 1e-12 * (std::fabs(lo) + std::fabs(hi) + std::fabs(m) + r);
            if (m + r < lo - slack || hi + slack < m - r) return false;
        }
    return true;
}

bool InfluenceArea::meets(const Triangle& tri, double distance) const {
    const DVec3 v[3] = {d3(tri.v0), d3(tri.v1), d3(tri.v2)};
    auto separated = [&](const DVec3& axis) {
        if (dot(axis, axis) == 0) return false;
        double t0 = kInf, t1 = -kInf, c0 = kInf, c1 = -kInf;
        for (const DVec3& p : v) {
            t0 = std::min(t0, dot(axis, p));
            t1 = std::max(t1, dot(axis, p));
        }
        for (const DVec3& p : corners_) {
            c0 = std::min(c0, dot(axis, p));
            c1 = std::max(c1, dot(axis, p));
        }
        // A relative margin keeps rounding from separating what touches.
        const double slack =
            1e-12 * (std::fabs(c0) + std::fabs(c1) + std::fabs(t0) + std::fabs(t1)) + distance * norm(axis);
        return t1 < c0 - slack || c1 + slack < t0;
    };
    for (const HalfSpace& h : planes_)
        if (separated(h.normal)) return false;
    const DVec3 e[3] = {v[1] - v[0], v[2] - v[1], v[0] - v[2]};
    if (separated(cross(e[0], e[1]))) return false;
    for (const DVec3& te : e)
        for (int k = 0; k < edge_count_; ++k)
            if (separated(cross(te, edges_[k]))) return false;
    return true;
}

Polygon InfluenceArea::clipped_projection(const Aabb& box, double z_lo, double z_hi, bool perspective) const {
    std::array<DVec3, 8> c;
    for (int i = 0; i < 8; ++i) c[i] = frame_.local(box_corner(box, i));
    Polygon out;
    auto add = [&](const DVec3& p) { out.push_back(perspective ? Point2{p.x / p.z, p.y / p.z} : Point2{p.x, p.y}); };
    for (const DVec3& p : c)
        if (p.z >= z_lo && p.z <= z_hi) add(p);
    for (int i = 0; i < 8; ++i)
        for (int k = 0; k < 3; ++k) {
            const int j = i | (1 << k);
            if (j == i) continue;
            for (const double z : {z_lo, z_hi}) {
                const double a = c[i].z - z, b = c[j].z - z;
                if ((a < 0 && b > 0) || (a > 0 && b < 0)) {
                    DVec3 p = c[i] + (c[j] - c[i]) * (a / (a - b));
                    p.z = z;  // exactly on the plane, so the perspective division is safe
                    add(p);
                }
            }
        }
    return out;
}

Ray PlaneArea::ray_through(Point2 w) const {
    const DVec3 o = frame_.world({w.x, w.y, 0});
    return {{float(o.x), float(o.y), float(o.z)}, 0.0f, direction_, float(depth_)};
}

PlaneArea::PlaneArea(Vec3 center, Vec3 direction, float width, float height, float depth, Vec3 up)
    : direction_(), depth_(depth) {
    check_positive(width, "width");
    check_positive(height, "height");
    check_positive(depth, "depth");
    frame_ = make_frame(center, direction, up);
    direction_ = {float(frame_.forward.x), float(frame_.forward.y), float(frame_.forward.z)};
    half_w_ = 0.5 * width;
    half_h_ = 0.5 * height;
    std::array<DVec3, 8> corners;
    for (int i = 0; i < 8; ++i)
        corners[i] = frame_.world({i & 1 ? half_w_ : -half_w_, i & 2 ? half_h_ : -half_h_, i & 4 ? depth_ : 0.0});
    const Frame& f = frame_;
    const std::array<HalfSpace, 6> planes = {
        half_space(f.right, f.world({half_w_, 0, 0})),      half_space(f.right * -1, f.world({-half_w_, 0, 0})),
        half_space(f.up, f.world({0, half_h_, 0})),         half_space(f.up * -1, f.world({0, -half_h_, 0})),
        half_space(f.forward, f.world({0, 0, depth_})),     half_space(f.forward * -1, f.origin)};
    finish_volume(corners, planes, {f.right, f.up, f.forward}, 3);
}

Polygon PlaneArea::projected_polygon(const Aabb& box, bool culled) const {
    const Polygon hull = convex_hull(clipped_projection(box, 0, depth_, false));
    return culled ? clip_rect(hull, -half_w_, -half_h_, half_w_, half_h_) : hull;
}

double PlaneArea::measure(const Polygon& poly) const {
    return poly.size() < 3 ? 0.0 : std::fabs(area(poly)) / (4 * half_w_ * half_h_);
}

double InfluenceArea::window_share(const Polygon& hull) const {
    if (hull.size() < 3) return 0;
    const Point2 window[4] = {{-half_w_, -half_h_}, {half_w_, -half_h_}, {half_w_, half_h_}, {-half_w_, half_h_}};
    if (std::all_of(std::begin(window), std::end(window), [&](const Point2& p) { return bvhlab::contains(hull, p); }))
        return 1;
    // What rounding leaves outside [0, 1] is clamped; nothing else can be outside it. Only a
    // box flat to the last bit, which has no area, can measure NaN (found by the fuzzer).
    const double m = measure(clip_rect(hull, -half_w_, -half_h_, half_w_, half_h_));
    return std::isnan(m) ? 0.0 : std::clamp(m, 0.0, 1.0);
}

double PlaneArea::probability(const Aabb& box) const {
    if (box.contains(bounds_)) return 1;  // every segment lies in the box (found by the fuzzer)
    // The box's extent along each axis of the OBB decides the common cases cheaply.
    const DVec3 c = (d3(box.lo) + d3(box.hi)) * 0.5 - frame_.origin, e = (d3(box.hi) - d3(box.lo)) * 0.5;
    const double x = dot(c, frame_.right), rx = dot(abs(frame_.right), e);
    const double y = dot(c, frame_.up), ry = dot(abs(frame_.up), e);
    const double z = dot(c, frame_.forward), rz = dot(abs(frame_.forward), e);
    if (x - rx > half_w_ || x + rx < -half_w_ || y - ry > half_h_ || y + ry < -half_h_ || z - rz > depth_ ||
        z + rz < 0)
        return 0;
    if (x + rx <= half_w_ && x - rx >= -half_w_ && y + ry <= half_h_ && y - ry >= -half_h_ && z + rz <= depth_ &&
        z - rz >= 0) {
        // Inside: the silhouette of a box seen along unit d is |dx| ey ez + |dy| ex ez + |dz| ex ey.
        const DVec3 d = abs(frame_.forward);
        return std::min(1.0, 4 * (d.x * e.y * e.z + d.y * e.x * e.z + d.z * e.x * e.y) / (4 * half_w_ * half_h_));
    }
    return window_share(projected_polygon(box, false));
}

PointArea::PointArea(Vec3 eye, Vec3 direction, float fov_h_deg, float fov_v_deg, float near, float far, Vec3 up,
                     PointDistribution distribution)
    : distribution_(distribution), near_(near), far_(far) {
    for (const auto& [v, name] : {std::pair{fov_h_deg, "horizontal field of view"}, {fov_v_deg, "vertical field of view"}})
        if (!(v > 0 && v < 180)) {
            std::ostringstream s;
            s << name << " must be in (0, 180) degrees, got " << v;
            fail(s.str());
        }
    check_positive(near, "near");
    check_positive(far, "far");
    if (!(near < far)) {
        std::ostringstream s;
        s << "near (" << near << ") must be less than far (" << far << ")";
        fail(s.str());
    }
    frame_ = make_frame(eye, direction, up);
    fov_h_ = double(fov_h_deg) * std::numbers::pi / 180;
    fov_v_ = double(fov_v_deg) * std::numbers::pi / 180;
    half_w_ = std::tan(fov_h_ / 2);
    half_h_ = std::tan(fov_v_ / 2);
    if (distribution_ == PointDistribution::angles) half_h_ /= std::cos(fov_h_ / 2);
    std::array<DVec3, 8> corners;
    for (int i = 0; i < 8; ++i) {
        const double z = i & 4 ? far_ : near_;
        corners[i] = frame_.world({(i & 1 ? half_w_ : -half_w_) * z, (i & 2 ? half_h_ : -half_h_) * z, z});
    }
    const Frame& f = frame_;
    const std::array<HalfSpace, 6> planes = {
        half_space(f.right - f.forward * half_w_, f.origin),        half_space(f.right * -1 - f.forward * half_w_, f.origin),
        half_space(f.up - f.forward * half_h_, f.origin),           half_space(f.up * -1 - f.forward * half_h_, f.origin),
        half_space(f.forward, f.world({0, 0, far_})),               half_space(f.forward * -1, f.world({0, 0, near_}))};
    std::array<DVec3, 6> edges = {f.right, f.up};
    for (int i = 0; i < 4; ++i) edges[2 + i] = corners[4 + i] - corners[i];
    finish_volume(corners, planes, edges, 6);
    window_measure_ = solid_angle({{-half_w_, -half_h_}, {half_w_, -half_h_}, {half_w_, half_h_}, {-half_w_, half_h_}});
}

Vec3 PointArea::direction_at(const Vec3& p) const {
    const DVec3 d = d3(p) - frame_.origin;
    const double n = norm(d);
    const DVec3 u = n > 0 ? d * (1 / n) : frame_.forward;
    return {float(u.x), float(u.y), float(u.z)};
}

Ray PointArea::ray_through(Point2 w) const {
    // From where the direction (w, 1) in the eye's frame crosses the near plane to the far plane.
    const DVec3 d = frame_.right * w.x + frame_.up * w.y + frame_.forward;
    const double n = norm(d);
    const DVec3 o = frame_.origin + d * near_;
    return {{float(o.x), float(o.y), float(o.z)}, 0.0f, {float(d.x / n), float(d.y / n), float(d.z / n)},
            float((far_ - near_) * n)};
}

Polygon PointArea::projected_polygon(const Aabb& box, bool culled) const {
    const Polygon hull = convex_hull(clipped_projection(box, near_, far_, true));
    return culled ? clip_rect(hull, -half_w_, -half_h_, half_w_, half_h_) : hull;
}

double PointArea::solid_angle(const Polygon& poly) const {
    double omega = 0;
    for (std::size_t i = 1; i + 1 < poly.size(); ++i)
        omega += triangle_solid_angle({poly[0].x, poly[0].y, 1}, {poly[i].x, poly[i].y, 1},
                                      {poly[i + 1].x, poly[i + 1].y, 1});
    return omega;
}

// Rays uniform in yaw and pitch: the direction (cos p sin y, sin p, cos p cos y) meets the
// image plane at (tan y, tan p / cos y). For each yaw the polygon's vertical extent maps to a
// pitch interval; its length, integrated over yaw by Gauss-Legendre between the points where
// the integrand is not smooth (vertices, and where an edge meets the pitch limits), is exact
// to rounding.
double PointArea::angle_measure(const Polygon& poly) const {
    if (poly.size() < 3) return 0;
    const double x_max = std::tan(fov_h_ / 2), t = std::tan(fov_v_ / 2), p_max = fov_v_ / 2;
    std::vector<double> breaks;
    const std::size_t n = poly.size();
    double lo = kInf, hi = -kInf;
    for (std::size_t i = 0; i < n; ++i) {
        const Point2 &a = poly[i], &b = poly[(i + 1) % n];
        lo = std::min(lo, a.x);
        hi = std::max(hi, a.x);
        breaks.push_back(a.x);
        if (a.x == b.x) continue;
        // y = p + q x meets y = +-t sqrt(1 + x^2): (q^2 - t^2) x^2 + 2 p q x + p^2 - t^2 = 0.
        const double q = (b.y - a.y) / (b.x - a.x), p = a.y - q * a.x;
        const double qa = q * q - t * t, qb = 2 * p * q, qc = p * p - t * t;
        const double disc = qb * qb - 4 * qa * qc;
        if (qa != 0 && disc >= 0)
            for (const double s : {-1.0, 1.0}) breaks.push_back((-qb + s * std::sqrt(disc)) / (2 * qa));
        else if (qa == 0 && qb != 0)
            breaks.push_back(-qc / qb);
    }
    lo = std::max(lo, -x_max);
    hi = std::min(hi, x_max);
    if (!(lo < hi)) return 0;
    breaks.push_back(lo);
    breaks.push_back(hi);
    std::sort(breaks.begin(), breaks.end());
    auto pitch_length = [&](double yaw) {
        const double x = std::tan(yaw);
        double y0 = kInf, y1 = -kInf;
        for (std::size_t i = 0; i < n; ++i) {
            const Point2 &a = poly[i], &b = poly[(i + 1) % n];
            if ((a.x <= x && x <= b.x) || (b.x <= x && x <= a.x)) {
                const double y = a.x == b.x ? a.y : a.y + (x - a.x) * (b.y - a.y) / (b.x - a.x);
                y0 = std::min(y0, y);
                y1 = std::max(y1, y);
                if (a.x == b.x) {
                    y0 = std::min(y0, b.y);
                    y1 = std::max(y1, b.y);
                }
            }
        }
        if (!(y0 <= y1)) return 0.0;
        const double c = std::cos(yaw);
        const double p0 = std::max(std::atan(y0 * c), -p_max), p1 = std::min(std::atan(y1 * c), p_max);
        return std::max(0.0, p1 - p0);
    };
    double sum = 0;
    for (std::size_t i = 0; i + 1 < breaks.size(); ++i) {
        const double a = std::max(breaks[i], lo), b = std::min(breaks[i + 1], hi);
        if (!(a < b)) continue;
        const double ya = std::atan(a), yb = std::atan(b), mid = (ya + yb) / 2, half = (yb - ya) / 2;
        for (std::size_t g = 0; g < kGaussX.size(); ++g) sum += kGaussW[g] * half * pitch_length(mid + half * kGaussX[g]);
    }
    return sum / (fov_h_ * fov_v_);
}

double PointArea::measure(const Polygon& poly) const {
    if (poly.size() < 3) return 0;
    switch (distribution_) {
        case PointDistribution::image: return std::fabs(area(poly)) / (4 * half_w_ * half_h_);
        case PointDistribution::solid_angle: return solid_angle(poly) / window_measure_;
        case PointDistribution::angles: return angle_measure(poly);
    }
    return 0;
}

// A box inside the frustum is seen whole: the faces that look at the eye tile its silhouette.
double PointArea::silhouette(const Aabb& box) const {
    // The faces the eye sees, and the corners they need.
    const DVec3 eye = frame_.origin;
    std::array<std::array<int, 4>, 3> faces;
    int face_count = 0;
    unsigned needed = 0;
    for (int axis = 0; axis < 3; ++axis) {
        const double e = eye[axis], lo = box.lo[axis], hi = box.hi[axis];
        if (lo == hi ? e == lo : (e >= lo && e <= hi)) continue;  // edge-on, or between the planes
        faces[face_count] = face(axis, e > hi ? 1 : 0);
        for (const int i : faces[face_count]) needed |= 1u << i;
        ++face_count;
    }
    // Those corners in local coordinates, by linearity: the low corner plus edge vectors.
    const DVec3 o = frame_.local(d3(box.lo));
    const DVec3 e = d3(box.hi) - d3(box.lo);
    const DVec3 ex{frame_.right.x * e.x, frame_.up.x * e.x, frame_.forward.x * e.x};
    const DVec3 ey{frame_.right.y * e.y, frame_.up.y * e.y, frame_.forward.y * e.y};
    const DVec3 ez{frame_.right.z * e.z, frame_.up.z * e.z, frame_.forward.z * e.z};
    std::array<DVec3, 8> c;
    std::array<Point2, 8> proj;  // on the image plane
    for (int i = 0; i < 8; ++i) {
        if (!(needed >> i & 1u)) continue;
        c[i] = o + (i & 1 ? ex : DVec3{}) + (i & 2 ? ey : DVec3{}) + (i & 4 ? ez : DVec3{});
        const double inv_z = 1 / c[i].z;
        proj[i] = {c[i].x * inv_z, c[i].y * inv_z};
    }
    double total = 0;
    for (int f = 0; f < face_count; ++f) {
        const auto& q = faces[f];
        if (distribution_ == PointDistribution::image) {
            // A quadrilateral's area is half the cross product of its diagonals.
            const Point2 &a = proj[q[0]], &b = proj[q[1]], &cc = proj[q[2]], &d = proj[q[3]];
            total += 0.5 * std::fabs((cc.x - a.x) * (d.y - b.y) - (cc.y - a.y) * (d.x - b.x));
        } else {
            total += triangle_solid_angle(c[q[0]], c[q[1]], c[q[2]]) + triangle_solid_angle(c[q[0]], c[q[2]], c[q[3]]);
        }
    }
    return distribution_ == PointDistribution::image ? total / (4 * half_w_ * half_h_) : total / window_measure_;
}

double PointArea::probability(const Aabb& box) const {
    if (box.contains(bounds_)) return 1;  // every segment lies in the box (found by the fuzzer)
    const Placement where = place(box);
    if (where == Placement::outside) return 0;
    if (where == Placement::inside && distribution_ != PointDistribution::angles) {
        const double p = silhouette(box);
        if (!std::isnan(p)) return std::clamp(p, 0.0, 1.0);
        // A box flat to the last bit, seen from on its plane: measured as a polygon instead
        // (found by the fuzzer).
    }
    return window_share(projected_polygon(box, false));
}

void first_covering(std::span<const InfluenceArea* const> areas, std::span<const Ray> rays, double cos_tolerance,
                    double tolerance, std::span<std::int32_t> out, int threads) {
    if (out.size() != rays.size())
        throw std::invalid_argument("first_covering: " + std::to_string(out.size()) + " answers for " +
                                    std::to_string(rays.size()) + " rays");
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 4096), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                const double length = length_in_double(rays[i].dir);
                std::int32_t found = -1;
                for (std::size_t a = 0; a < areas.size() && found < 0; ++a)
                    if (areas[a]->covers(rays[i], length, cos_tolerance, tolerance)) found = std::int32_t(a);
                out[i] = found;
            }
        });
    });
}

}  // namespace bvhlab
