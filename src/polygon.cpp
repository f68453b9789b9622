#include "bvhlab/polygon.h"

#include <algorithm>

namespace bvhlab {
namespace {

double cross(const Point2& o, const Point2& a, const Point2& b) {
    return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
}

// Keeps the part of `poly` where f(p) >= 0, f affine along edges.
template <class F>
Polygon clip_half_plane(const Polygon& poly, F&& f) {
    Polygon out;
    const std::size_t n = poly.size();
    for (std::size_t i = 0; i < n; ++i) {
        const Point2& a = poly[i];
        const Point2& b = poly[(i + 1) % n];
        const double fa = f(a), fb = f(b);
        if (fa >= 0) out.push_back(a);
        if ((fa >= 0) != (fb >= 0)) {
            const double s = fa / (fa - fb);
            out.push_back({a.x + s * (b.x - a.x), a.y + s * (b.y - a.y)});
        }
    }
    return out;
}

}  // namespace

Polygon convex_hull(Polygon p) {
    std::sort(p.begin(), p.end(), [](const Point2& a, const Point2& b) { return a.x < b.x || (a.x == b.x && a.y < b.y); });
    p.resize(std::size_t(
        std::unique(p.begin(), p.end(), [](const Point2& a, const Point2& b) { return a.x == b.x && a.y == b.y; }) -
        p.begin()));
    if (p.size() < 3) return p;
    Polygon hull;
    for (std::size_t i = 0; i < 2 * p.size() && i < Polygon::kCapacity; ++i) hull.push_back({0, 0});
    std::size_t k = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {  // lower hull
        while (k >= 2 && cross(hull[k - 2], hull[k - 1], p[i]) <= 0) --k;
        hull[k++] = p[i];
    }
    for (std::size_t i = p.size() - 1, lower = k + 1; i-- > 0;) {  // upper hull
        while (k >= lower && cross(hull[k - 2], hull[k - 1], p[i]) <= 0) --k;
        hull[k++] = p[i];
    }
    hull.resize(k - 1);
    return hull;
}

Polygon clip_convex(const Polygon& poly, const Polygon& clip) {
    Polygon out = poly;
    for (std::size_t i = 0; i < clip.size() && !out.empty(); ++i) {
        const Point2 a = clip[i], b = clip[(i + 1) % clip.size()];
        out = clip_half_plane(out, [&](const Point2& p) { return cross(a, b, p); });
    }
    return out;
}

Polygon clip_rect(const Polygon& poly, double x0, double y0, double x1, double y1) {
    Polygon out = clip_half_plane(poly, [&](const Point2& p) { return p.x - x0; });
    out = clip_half_plane(out, [&](const Point2& p) { return x1 - p.x; });
    out = clip_half_plane(out, [&](const Point2& p) { return p.y - y0; });
    return clip_half_plane(out, [&](const Point2& p) { return y1 - p.y; });
}

double area(std::span<const Point2> p) {
    double a = 0;
    for (std::size_t i = 0, n = p.size(); i < n; ++i) {
        const Point2& u = p[i];
        const Point2& v = p[(i + 1) % n];
        a += u.x * v.y - u.y * v.x;
    }
    return 0.5 * a;
}

bool contains(const Polygon& poly, const Point2& p) {
    for (std::size_t i = 0, n = poly.size(); i < n; ++i)
        if (cross(poly[i], poly[(i + 1) % n], p) < 0) return false;
    return poly.size() >= 3;
}

}  // namespace bvhlab
