// Vectors, boxes and rays: the value types every other header speaks in.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

namespace bvhlab {

inline constexpr float kInf = std::numeric_limits<float>::infinity();

struct Vec3 {
    float x = 0, y = 0, z = 0;

    [[nodiscard]] constexpr float operator[](int k) const { return k == 0 ? x : (k == 1 ? y : z); }
    constexpr float& operator[](int k) { return k == 0 ? x : (k == 1 ? y : z); }
};

[[nodiscard]] constexpr Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
[[nodiscard]] constexpr Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
[[nodiscard]] constexpr Vec3 operator*(Vec3 a, float s) { return {a.x * s, a.y * s, a.z * s}; }
[[nodiscard]] constexpr Vec3 operator*(Vec3 a, Vec3 b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
[[nodiscard]] constexpr float dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
[[nodiscard]] constexpr Vec3 cross(Vec3 a, Vec3 b) {
    return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
[[nodiscard]] inline Vec3 min(Vec3 a, Vec3 b) { return {std::min(a.x, b.x), std::min(a.y, b.y), std::min(a.z, b.z)}; }
[[nodiscard]] inline Vec3 max(Vec3 a, Vec3 b) { return {std::max(a.x, b.x), std::max(a.y, b.y), std::max(a.z, b.z)}; }
[[nodiscard]] inline float length(Vec3 a) { return std::sqrt(dot(a, a)); }
[[nodiscard]] inline double length_in_double(Vec3 a) {
    return std::sqrt(double(a.x) * a.x + double(a.y) * a.y + double(a.z) * a.z);
}

// Axis-aligned bounding box. The default box is empty (lo = +inf, hi = -inf), so that
// extending it by anything gives that thing.
struct Aabb {
    Vec3 lo{kInf, kInf, kInf};
    Vec3 hi{-kInf, -kInf, -kInf};

    void extend(Vec3 p) { lo = min(lo, p); hi = max(hi, p); }
    void extend(const Aabb& b) { lo = min(lo, b.lo); hi = max(hi, b.hi); }
    [[nodiscard]] bool empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
    [[nodiscard]] Vec3 extent() const { return hi - lo; }
    [[nodiscard]] Vec3 center() const { return (lo + hi) * 0.5f; }
    [[nodiscard]] float half_area() const {
        if (empty()) return 0.0f;
        const Vec3 e = extent();
        return e.x * e.y + e.y * e.z + e.z * e.x;
    }
    [[nodiscard]] bool overlaps(const Aabb& b) const {  // touching counts
        return lo.x <= b.hi.x && lo.y <= b.hi.y && lo.z <= b.hi.z && b.lo.x <= hi.x && b.lo.y <= hi.y && b.lo.z <= hi.z;
    }
    [[nodiscard]] bool contains(const Aabb& b) const {
        return lo.x <= b.lo.x && lo.y <= b.lo.y && lo.z <= b.lo.z &&
               hi.x >= b.hi.x && hi.y >= b.hi.y && hi.z >= b.hi.z;
    }
};

// A ray with the segment [tmin, tmax]; the member order is the (n, 8) float32 batch layout
// `ox oy oz tmin dx dy dz tmax`, so a batch can be viewed as a span of Ray without copying.
struct Ray {
    Vec3 org;
    float tmin = 0.0f;
    Vec3 dir;
    float tmax = kInf;
};
static_assert(sizeof(Ray) == 8 * sizeof(float));

// A hit: distance along the ray, input index of the triangle, barycentrics of v1 and v2
// (the point is (1 - u - v) v0 + u v1 + v v2). A miss is t = +inf, prim = -1.
struct Hit {
    float t = kInf;
    std::int32_t prim = -1;
    float u = 0.0f;
    float v = 0.0f;

    [[nodiscard]] bool found() const { return prim >= 0; }
};

// Where a batch writes its answers: Hit records side by side, or each field to an array of its
// own (as the Python package takes them, so that nothing is copied after the trace).
class HitSink {
public:
    struct Columns {
        float* t;
        std::int32_t* prim;
        float* u;
        float* v;
    };
    // Implicit, so that records (a span or a vector of them) are a sink.
    HitSink(std::span<Hit> records) : records_(records.data()), size_(records.size()) {}
    HitSink(std::vector<Hit>& records) : HitSink(std::span<Hit>(records)) {}
    HitSink(const Columns& columns, std::size_t size) : columns_(columns), size_(size) {}

    [[nodiscard]] std::size_t size() const { return size_; }
    void operator()(std::size_t i, const Hit& hit) const {
        if (records_) {
            records_[i] = hit;
            return;
        }
        columns_.t[i] = hit.t;
        columns_.prim[i] = hit.prim;
        columns_.u[i] = hit.u;
        columns_.v[i] = hit.v;
    }

private:
    Hit* records_ = nullptr;
    Columns columns_{};
    std::size_t size_ = 0;
};

}  // namespace bvhlab
