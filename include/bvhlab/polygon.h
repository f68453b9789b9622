// Convex polygons in the plane: what the hit probability of a box under an influence area is
// measured on (projections of boxes clipped to a window).
#pragma once

#include <span>
#include <vector>

namespace bvhlab {

struct Point2 {
    double x = 0, y = 0;
};

using Polygon = std::vector<Point2>;  // convex, counter-clockwise

// Convex hull (Andrew's monotone chain), counter-clockwise, collinear points dropped.
[[nodiscard]] Polygon convex_hull(std::vector<Point2> points);

// The part of convex `poly` inside convex counter-clockwise `clip` (Sutherland-Hodgman).
[[nodiscard]] Polygon clip_convex(const Polygon& poly, const Polygon& clip);

// The part of `poly` inside the rectangle [x0, x1] x [y0, y1].
[[nodiscard]] Polygon clip_rect(const Polygon& poly, double x0, double y0, double x1, double y1);

// Signed area (shoelace): positive for counter-clockwise polygons.
[[nodiscard]] double area(std::span<const Point2> poly);

}  // namespace bvhlab
