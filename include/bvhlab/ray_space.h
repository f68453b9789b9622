// Ray-space local trees and grids: a local BVH whose boxes are taken in the space of an area's
// own rays, where those rays are parallel to z, or a grid over that space's window. For a plane
// area that space is the area's frame (window x, y and depth z); for a point area it is the
// perspective frame of its eye (image u = x / z, v = y / z, and depth z), in which every ray
// from the eye is a line of constant (u, v). There a box test of an own ray is a 2-D
// point-in-rectangle test plus a depth interval: six comparisons a box, no arithmetic, and
// boxes that are tight around what the rays see; a grid cell holds every triangle whose box
// meets it, nearest first. Triangles are still tested in world space with the world ray, so no
// answer changes; the boxes are widened by a margin that dwarfs every rounding involved
// (docs/coherent.md, "Ray-space trees and grids").
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "bvhlab/area.h"
#include "bvhlab/build.h"
#include "bvhlab/lanes.h"
#include "bvhlab/triangle_bvh.h"
#include "bvhlab/wide_traverse.h"

namespace bvhlab {

// An own ray in ray space: its (x, y) (a point area's (u, v)) and the map t -> z = z0 + t dz.
struct SpaceRay {
    float x, y, z0, dz;
};

// The ray space of a plane or point area.
class RaySpace {
public:
    // The space of `area` (nullopt for an area that is neither a plane nor a point area) for a
    // scene whose triangles lie in `bounds`, with `tolerance` the scene's (Scene::tolerance).
    [[nodiscard]] static std::optional<RaySpace> of(const InfluenceArea& area, const Aabb& bounds, double tolerance);

    // The box of the triangle's image in ray space, widened by the margin and rounded outward.
    [[nodiscard]] Aabb bounds(const Triangle& tri) const;
    // Whether the ray, one of the area's (origin within the tolerance of its volume), is an own
    // ray that the ray-space boxes are made for, and its position there (`out`): a plane area's
    // ray of its direction to the bit, a point area's ray whose line passes the eye within the
    // tolerance; either inside the window (give or take the tolerance) and from an origin inside
    // the region the margin was made for (the scene's bounds, the eye or window, the near face).
    [[nodiscard]] bool own(const Ray& ray, SpaceRay& out) const {
        // In float: each rounding here is some 1e-7 of the scale, far inside the margin.
        if (!(std::fabs(ray.org.x) <= reach_ && std::fabs(ray.org.y) <= reach_ && std::fabs(ray.org.z) <= reach_))
            return false;
        const Vec3 w = ray.org - origin_, d = ray.dir;
        const float dz = dot(d, forward_);
        float x, y;
        if (!radial_) {
            if (std::memcmp(&ray.dir, &direction_, sizeof(Vec3)) != 0) return false;
            x = dot(w, right_);
            y = dot(w, up_);
        } else {
            // The line's distance from the eye, |w x d| / |d|, against the tolerance.
            const Vec3 c = cross(w, d);
            if (!(dz > 0) || dot(c, c) > offset2_ * dot(d, d)) return false;
            const float scale = depth_ / dz;
            x = dot(d, right_) * scale;
            y = dot(d, up_) * scale;
        }
        if (!(std::fabs(x) <= extent_x_ && std::fabs(y) <= extent_y_)) return false;
        out = {x, y, dot(w, forward_), dz};
        return true;
    }
    // Window coordinates per ray-space x and y: 1, or a point area's 1 / depth of its image plane.
    [[nodiscard]] double window_per_unit() const { return window_per_unit_; }

private:
    RaySpace() = default;
    Frame frame_;
    // The frame in float, for own: its origin (eye or window centre) and axes.
    Vec3 origin_{}, right_{}, up_{}, forward_{};
    Vec3 direction_{};      // a plane area's direction (its own rays')
    bool radial_ = false;   // a point area
    float reach_ = 0;       // own rays start within this of 0 on every axis
    double margin_ = 0;     // widening of every coordinate of a plane area's space, and of depth
    double tolerance_ = 0;  // the scene's
    float depth_ = 1;       // a point area's image plane: its space is (depth u, depth v, z)
    double window_per_unit_ = 1;
    float extent_x_ = 0;    // the largest |x| and |y| of an own ray: the window's, and a little
    float extent_y_ = 0;    // more (boxes are cut to them)
    float offset2_ = 0;     // the squared tolerance of an own ray's line to the eye
};

namespace detail {

// The node intersector of a ray-space tree for one own ray: child i is met when the ray's (x, y)
// lies in its rectangle and its depth range meets the segment's; its entry distance is where
// the ray reaches the box's near depth.
template <int N, class LeafPrefetch>
class SpaceNodes : public WideNodeWalk<N, LeafPrefetch> {
public:
    using F = typename Lanes<N>::F;
    using Met = typename WideNodeWalk<N, LeafPrefetch>::Met;
    struct Segment {
        F near, far;  // the segment's depth range
    };

    SpaceNodes(const WideBvh<N>& bvh, const SpaceRay& ray, const LeafPrefetch& leaf_prefetch)
        : WideNodeWalk<N, LeafPrefetch>(bvh, leaf_prefetch), ray_(ray), x_(splat<N>(ray.x)), y_(splat<N>(ray.y)),
          z0_(splat<N>(ray.z0)), inv_dz_(splat<N>(1.0f / ray.dz)) {}

    [[nodiscard]] Segment segment(float tmin, float far) const {
        return {splat<N>(ray_.z0 + tmin * ray_.dz), splat<N>(ray_.z0 + far * ray_.dz)};
    }
    [[nodiscard]] unsigned meet(std::uint32_t index, const Segment& s, Met& met) const {
        const auto& b = this->visit(index, met).bounds;
        const F lo_z = load_lanes<N>(b[4]);
        const auto in = (load_lanes<N>(b[0]) <= x_) & (load_lanes<N>(b[1]) >= x_) & (load_lanes<N>(b[2]) <= y_) &
                        (load_lanes<N>(b[3]) >= y_) & (lo_z <= s.far) & (load_lanes<N>(b[5]) >= s.near);
        met.t = (lo_z - z0_) * inv_dz_;
        return mask_bits<N>(in);
    }

private:
    SpaceRay ray_;
    F x_, y_, z0_, inv_dz_;
};

}  // namespace detail

template <Mode mode, class Stats>
Hit TriangleBvh::intersect_in_space(const Ray& ray, const SpaceRay& space, Stats& stats) const {
    Record<mode> record;
    if constexpr (mode == Mode::all) record.shared.shared = &shared_;
    Deferred<LeafRay> shear;
    const auto leaf = [&](std::uint32_t first, std::uint32_t count, float& tmax) {
        if (!shear) shear.emplace(ray);
        return wide_leaf<mode>(*shear, ray.tmin, first, count, tmax, stats, record);
    };
    const auto prefetch = [&](std::uint32_t first, std::uint32_t) { __builtin_prefetch(packets_.data() + first); };
    const auto walk = [&]<int N>(const WideBvh<N>& tree) {
        if (tree.nodes.empty()) return;
        // The root's box first: six comparisons here, and most misses end at it.
        stats.box(1);
        const Aabb root = tree.root.bounds();
        const float near = space.z0 + ray.tmin * space.dz, far = space.z0 + BoxRay::far_distance(ray.tmax) * space.dz;
        if (!(root.lo.x <= space.x && space.x <= root.hi.x && root.lo.y <= space.y && space.y <= root.hi.y &&
              root.lo.z <= far && near <= root.hi.z))
            return;
        const detail::SpaceNodes<N, decltype(prefetch)> nodes(tree, space, prefetch);
        detail::walk<mode>(nodes, TraversalEntry{0, 0, 0.0f}, ray.tmin, ray.tmax, stats, leaf);
    };
    if (width_ == 8) walk(wide8_);
    else walk(wide4_);
    return record.hit;
}

// How a ray-space structure holds its triangles: as a tree whose boxes are taken in ray space,
// or as a grid over the window, each cell's triangles in packets in order of their nearest
// depth. An own ray meets the triangles of one cell, the nearest first.
enum class SpaceLayout { tree, grid };
inline constexpr std::array<const char*, 2> kSpaceLayoutNames = {"tree", "grid"};

// A local structure in an area's ray space over given triangles (world-space triangle packets,
// found by their ray-space boxes: through a 4- or 8-wide tree or a grid), for the area's own rays.
class SpaceBvh {
public:
    // Over `triangles`, which are faces `faces` of the mesh (hits report those). A tree is
    // built by SAH in ray space (`params`: its width, 4 or 8 (2 is taken as 4), bins, leaf sizes
    // and costs; object splits); a grid has about one cell for every kTrianglesPerCell
    // triangles, fewer where large triangles would put more than kCellsPerTriangle cells a
    // triangle.
    SpaceBvh(const RaySpace& space, std::span<const Triangle> triangles, std::span<const std::uint32_t> faces,
             const BuildParams& params, int threads, SpaceLayout layout = SpaceLayout::tree);
    static constexpr double kTrianglesPerCell = 4;
    static constexpr double kCellsPerTriangle = 6;

    [[nodiscard]] const RaySpace& space() const { return space_; }
    [[nodiscard]] SpaceLayout layout() const { return layout_; }
    [[nodiscard]] std::size_t memory_bytes() const {
        return tree_->memory_bytes() + grid_.start.size() * sizeof(std::uint32_t) +
               grid_.near.size() * (sizeof(float) + sizeof(std::uint8_t));
    }
    // The grid's cells across and up (0 for a tree).
    [[nodiscard]] int cells_x() const { return grid_.nx; }
    [[nodiscard]] int cells_y() const { return grid_.ny; }

    // An own ray (`space`: RaySpace::own's answer for `ray`), as TriangleBvh::intersect answers it.
    template <Mode mode, class Stats>
    [[nodiscard]] Hit intersect(const Ray& ray, const SpaceRay& space, Stats& stats) const {
        if (layout_ == SpaceLayout::grid) return intersect_in_grid<mode>(ray, space, stats);
        return tree_->intersect_in_space<mode>(ray, space, stats);
    }

private:
    // Cells of ray-space x and y: cell(x) = clamp(int((x - x0) sx), 0, n - 1). The map is
    // monotone in x (a float difference and product, then a floor), so a triangle entered in
    // the cells from its box's lower corner's to its upper corner's is in the cell of every
    // (x, y) its box holds.
    struct Grid {
        int nx = 0, ny = 0;
        float x0 = 0, y0 = 0, sx = 0, sy = 0;
        std::vector<std::uint32_t> start;  // cell c's packets: [start[c], start[c + 1]), c = y nx + x
        std::vector<float> near;           // each packet's least near depth (its first triangle's)
        std::vector<std::uint8_t> count;   // each packet's triangles
        [[nodiscard]] static int at(float x, float x0, float s, int n) {
            const float f = (x - x0) * s;
            return f >= 0 ? (f < float(n) ? int(f) : n - 1) : 0;  // NaN: 0
        }
        [[nodiscard]] std::size_t cell(float x, float y) const {
            return std::size_t(at(y, y0, sy, ny)) * std::size_t(nx) + std::size_t(at(x, x0, sx, nx));
        }
    };
    void build_grid(std::span<const Triangle> triangles, std::span<const std::uint32_t> faces, int threads);
    // An own ray through the grid: its cell's packets in order, until one starts beyond the
    // segment's far depth (the ray-space tree's rule for a box, SpaceNodes), which shrinks with
    // each hit in closest mode. Every triangle the ray can meet is in its cell, and every
    // packet passed over holds only triangles beyond that depth, so the answer is the tree's.
    template <Mode mode, class Stats>
    [[nodiscard]] Hit intersect_in_grid(const Ray& ray, const SpaceRay& space, Stats& stats) const {
        TriangleBvh::Record<mode> record;
        if constexpr (mode == Mode::all) record.shared.shared = &tree_->shared_;
        TriangleBvh::Deferred<TriangleBvh::LeafRay> shear;
        stats.box(1);  // the cell's look-up
        const std::size_t c = grid_.cell(space.x, space.y);
        float tmax = ray.tmax;
        float far = space.z0 + BoxRay::far_distance(tmax) * space.dz;
        for (std::uint32_t k = grid_.start[c], end = grid_.start[c + 1]; k < end; ++k) {
            if (grid_.near[k] > far) break;
            if (!shear) shear.emplace(ray);
            stats.leaf();
            if (tree_->wide_leaf<mode>(*shear, ray.tmin, k, grid_.count[k], tmax, stats, record)) break;
            if constexpr (mode == Mode::closest) far = space.z0 + BoxRay::far_distance(tmax) * space.dz;
        }
        return record.hit;
    }

    RaySpace space_;
    SpaceLayout layout_ = SpaceLayout::tree;
    // A tree: the tree. A grid: the packets (its packets_; no nodes), in cell order.
    std::unique_ptr<TriangleBvh> tree_;
    Grid grid_;
};

}  // namespace bvhlab
