// The original program's PAH probability (paper.h): its silhouette, projection and polygon
// overlap, reproduced rule for rule, so that its estimates and its trees can be rerun.
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "bvhlab/paper.h"

namespace bvhlab {
namespace {

struct P2 {
    double x, y;
};

double cross(P2 a, P2 b) { return a.x * b.y - a.y * b.x; }
P2 minus(P2 a, P2 b) { return {a.x - b.x, a.y - b.y}; }

// The original's point-in-convex-polygon test: p is on the same side of every edge as of the
// closing edge (or of the first edge with a non-zero side); points on an edge are inside.
bool inside(const std::vector<P2>& poly, P2 p) {
    if (poly.empty()) return false;
    const std::size_t m = poly.size();
    double sign = cross(minus(poly[0], poly[m - 1]), minus(p, poly[m - 1]));
    for (std::size_t i = 0; i + 1 < m; ++i) {
        const double c = cross(minus(poly[i + 1], poly[i]), minus(p, poly[i]));
        if (sign == 0) sign = c;
        if (c * sign < 0) return false;
    }
    return true;
}

// Where segments a1a2 and b1b2 cross, the lines' intersection accepted when it lies within
// 0.01 of both segments' boxes (parallel lines never cross).
bool crossing(P2 a1, P2 a2, P2 b1, P2 b2, P2& out) {
    const double A1 = a2.y - a1.y, B1 = a1.x - a2.x, C1 = A1 * a1.x + B1 * a1.y;
    const double A2 = b2.y - b1.y, B2 = b1.x - b2.x, C2 = A2 * b1.x + B2 * b1.y;
    const double det = A1 * B2 - A2 * B1;
    if (det == 0) return false;
    out = {(B2 * C1 - B1 * C2) / det, (A1 * C2 - A2 * C1) / det};
    constexpr double tol = 0.01;
    const auto on = [&](P2 s, P2 e) {
        return std::min(s.x, e.x) <= out.x + tol && std::max(s.x, e.x) >= out.x - tol &&
               std::min(s.y, e.y) <= out.y + tol && std::max(s.y, e.y) >= out.y - tol;
    };
    return on(a1, a2) && on(b1, b2);
}

// The original's overlap of two convex polygons: the corners of each inside the other and the
// edges' crossings, ordered by angle about their mean, area by the shoelace formula.
double overlap_area(const std::vector<P2>& a, const std::vector<P2>& b) {
    if (a.empty() || b.empty()) return 0;
    std::vector<P2> pts;
    for (const P2 p : a)
        if (inside(b, p)) pts.push_back(p);
    for (const P2 p : b)
        if (inside(a, p)) pts.push_back(p);
    for (std::size_t i = 0; i < a.size(); ++i)
        for (std::size_t j = 0; j < b.size(); ++j) {
            P2 x;
            if (crossing(a[i], a[(i + 1) % a.size()], b[j], b[(j + 1) % b.size()], x)) pts.push_back(x);
        }
    if (pts.size() < 3) return 0;
    P2 c{0, 0};
    for (const P2 p : pts) c = {c.x + p.x, c.y + p.y};
    c = {c.x / double(pts.size()), c.y / double(pts.size())};
    std::vector<std::pair<double, P2>> by_angle;
    for (const P2 p : pts) by_angle.push_back({std::atan2(p.y - c.y, p.x - c.x), p});
    std::stable_sort(by_angle.begin(), by_angle.end(), [](const auto& l, const auto& r) { return l.first > r.first; });
    double twice = 0;
    for (std::size_t i = 0; i < by_angle.size(); ++i) {
        const P2 p = by_angle[i].second, q = by_angle[(i + 1) % by_angle.size()].second;
        twice += p.x * q.y - p.y * q.x;
    }
    return std::fabs(twice / 2);
}

// The box's silhouette for a set of visible faces (face 2k + s: axis k, s = 0 its low side),
// as its corners in order round the contour (corner bit k set: the high side of axis k). The
// contour is made of the edges with exactly one visible neighbouring face.
std::vector<int> silhouette(const std::array<bool, 6>& visible) {
    std::vector<std::array<int, 2>> edges;
    for (int j = 0; j < 3; ++j) {  // edges along axis j
        const int a = (j + 1) % 3, b = (j + 2) % 3;
        for (int sa = 0; sa < 2; ++sa)
            for (int sb = 0; sb < 2; ++sb) {
                if (visible[std::size_t(2 * a + sa)] == visible[std::size_t(2 * b + sb)]) continue;
                const int base = (sa << a) | (sb << b);
                edges.push_back({base, base | (1 << j)});
            }
    }
    std::vector<int> loop;
    if (edges.empty()) return loop;
    loop.push_back(edges[0][0]);
    int at = edges[0][1];
    std::vector<bool> used(edges.size(), false);
    used[0] = true;
    while (at != loop[0]) {
        loop.push_back(at);
        bool moved = false;
        for (std::size_t e = 0; e < edges.size() && !moved; ++e) {
            if (used[e] || (edges[e][0] != at && edges[e][1] != at)) continue;
            used[e] = true;
            at = edges[e][0] == at ? edges[e][1] : edges[e][0];
            moved = true;
        }
        if (!moved) break;
    }
    return loop;
}

}  // namespace

double paper_probability(const InfluenceArea& area, const Aabb& box) {
    const auto* point = dynamic_cast<const PointArea*>(&area);
    const Frame& f = area.frame();
    std::array<bool, 6> visible{};
    bool any = false;
    for (int k = 0; k < 3; ++k) {
        if (point) {  // which slabs the eye lies outside
            const double e = f.origin[k];
            visible[std::size_t(2 * k)] = e < double(box.lo[k]);
            visible[std::size_t(2 * k + 1)] = e > double(box.hi[k]);
        } else {  // which faces the direction sees, components within 0.01 of zero ignored
            const double d = f.forward[k];
            visible[std::size_t(2 * k)] = d > 0.01;
            visible[std::size_t(2 * k + 1)] = d < -0.01;
        }
        any = any || visible[std::size_t(2 * k)] || visible[std::size_t(2 * k + 1)];
    }
    if (!any) return 0;  // the eye inside the box's slabs
    const double sx = point ? std::tan(point->fov_h() / 2) : area.half_width();
    const double sy = point ? std::tan(point->fov_v() / 2) : area.half_height();
    std::vector<P2> hull;
    for (const int c : silhouette(visible)) {
        const DVec3 corner{double(c & 1 ? box.hi.x : box.lo.x), double(c & 2 ? box.hi.y : box.lo.y),
                           double(c & 4 ? box.hi.z : box.lo.z)};
        const DVec3 l = f.local(corner);
        hull.push_back(point ? P2{l.x / l.z / sx, l.y / l.z / sy} : P2{l.x / sx, l.y / sy});
    }
    if (hull.size() < 3) return 0;
    static const std::vector<P2> window = {{-1, -1}, {1, -1}, {1, 1}, {-1, 1}};
    return std::min(overlap_area(hull, window) / 4, 1.0);
}

}  // namespace bvhlab
