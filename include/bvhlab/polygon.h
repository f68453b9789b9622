// Convex polygons in the plane: what the hit probability of a box under an influence area is
// measured on (projections of boxes clipped to a window).
#pragma once

#include <algorithm>
#include <array>
#include <cstddef>
#include <initializer_list>
#include <span>
#include <stdexcept>

namespace bvhlab {

struct Point2 {
    double x, y;
};

// A polygon (or a point set) held inline: the hit-probability path measures many of them,
// and never needs more than a box's clipped projection can have (at most 32 points before
// the hull, 4 more per clipping line).
class Polygon {
public:
    static constexpr std::size_t kCapacity = 96;

    Polygon() = default;
    Polygon(std::initializer_list<Point2> points) {
        for (const Point2& p : points) push_back(p);
    }
    Polygon(const Polygon& other) : size_(other.size_) { std::copy_n(other.points_.data(), size_, points_.data()); }
    Polygon& operator=(const Polygon& other) {
        size_ = other.size_;
        std::copy_n(other.points_.data(), size_, points_.data());
        return *this;
    }

    void push_back(const Point2& p) {
        if (size_ == kCapacity) throw std::length_error("polygon: too many vertices");
        points_[size_++] = p;
    }
    void resize(std::size_t n) { size_ = std::min(n, size_); }
    [[nodiscard]] std::size_t size() const { return size_; }
    [[nodiscard]] bool empty() const { return size_ == 0; }
    [[nodiscard]] Point2& operator[](std::size_t i) { return points_[i]; }
    [[nodiscard]] const Point2& operator[](std::size_t i) const { return points_[i]; }
    [[nodiscard]] Point2* begin() { return points_.data(); }
    [[nodiscard]] Point2* end() { return points_.data() + size_; }
    [[nodiscard]] const Point2* begin() const { return points_.data(); }
    [[nodiscard]] const Point2* end() const { return points_.data() + size_; }
    operator std::span<const Point2>() const { return {points_.data(), size_}; }

private:
    std::array<Point2, kCapacity> points_;  // only the first size_ are set
    std::size_t size_ = 0;
};

// Convex hull (Andrew's monotone chain), counter-clockwise, collinear points dropped.
[[nodiscard]] Polygon convex_hull(Polygon points);

// The part of convex `poly` inside convex counter-clockwise `clip` (Sutherland-Hodgman).
[[nodiscard]] Polygon clip_convex(const Polygon& poly, const Polygon& clip);

// The part of `poly` inside the rectangle [x0, x1] x [y0, y1].
[[nodiscard]] Polygon clip_rect(const Polygon& poly, double x0, double y0, double x1, double y1);

// Is p inside the convex counter-clockwise `poly` (its boundary included)?
[[nodiscard]] bool contains(const Polygon& poly, const Point2& p);

// Signed area (shoelace): positive for counter-clockwise polygons.
[[nodiscard]] double area(std::span<const Point2> poly);

}  // namespace bvhlab
