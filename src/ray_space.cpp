#include "bvhlab/ray_space.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "parallel.h"

namespace bvhlab {
namespace {

// The margin a ray-space box is widened by, as a share of the scale of the region own rays and
// triangles lie in (its largest extent plus its largest coordinate), as Scene's reach: beyond
// every rounding that separates what an own ray meets from its box. The world-space triangle
// test reports a hit within some ten float roundings of that scale of the true triangle (the
// vertices taken relative to the origin and sheared, each a rounding); an own ray's position
// is its coordinates rounded once to float, its depth range a product and a sum in float; a
// plane area's rays drift from the frame's z axis by the rounding of their direction to float,
// under 1e-7 of the distance travelled. Together a few 1e-6 of the scale.
constexpr double kMarginShare = 4e-5;

float below(double x) { return std::nextafter(float(x), -kInf); }
float above(double x) { return std::nextafter(float(x), kInf); }

}  // namespace

std::optional<RaySpace> RaySpace::of(const InfluenceArea& area, const Aabb& bounds, double tolerance) {
    const auto* plane = dynamic_cast<const PlaneArea*>(&area);
    const auto* point = dynamic_cast<const PointArea*>(&area);
    if (!plane && !point) return std::nullopt;
    RaySpace s;
    s.frame_ = area.frame();
    const auto f = [](const DVec3& v) { return Vec3{float(v.x), float(v.y), float(v.z)}; };
    s.origin_ = f(s.frame_.origin);
    s.right_ = f(s.frame_.right);
    s.up_ = f(s.frame_.up);
    s.forward_ = f(s.frame_.forward);
    s.tolerance_ = tolerance;
    // Own rays start in the scene's bounds, at the eye or window, or on the near face.
    Aabb region = bounds;
    const DVec3& o = s.frame_.origin;
    region.extend(Vec3{float(o.x), float(o.y), float(o.z)});
    for (int c = 0; c < 4; ++c) {  // the near face's corners (bit 4 clear)
        const DVec3& p = area.corners()[std::size_t(c)];
        region.extend(Vec3{float(p.x), float(p.y), float(p.z)});
    }
    double largest = 0;
    for (int k = 0; k < 3; ++k)
        largest = std::max({largest, std::fabs(double(region.lo[k])), std::fabs(double(region.hi[k]))});
    s.reach_ = float(largest);
    s.margin_ = kMarginShare * (double(length(region.extent())) + largest) + tolerance;
    // Own rays cross the window (their origins in the volume, give or take the tolerance); 1%
    // more is allowed.
    if (plane) {
        s.direction_ = plane->direction_at({});
        s.extent_x_ = float(1.01 * area.half_width() + s.margin_);
        s.extent_y_ = float(1.01 * area.half_height() + s.margin_);
        return s;
    }
    s.radial_ = true;
    s.offset2_ = float(tolerance * tolerance);
    // The image plane at the scene's depth, so that image and depth are alike in scale for SAH.
    const Vec3 c = bounds.empty() ? Vec3{} : bounds.center();
    s.depth_ = float(std::max(point->near(), dot(d3(c) - o, s.frame_.forward)));
    s.window_per_unit_ = 1 / double(s.depth_);
    s.extent_x_ = float(1.01 * s.depth_ * area.half_width());
    s.extent_y_ = float(1.01 * s.depth_ * area.half_height());
    return s;
}

Aabb RaySpace::bounds(const Triangle& tri) const {
    const Vec3 v[3] = {tri.v0, tri.v1, tri.v2};
    double p[3][3];
    double lo[3] = {kInf, kInf, kInf}, hi[3] = {-kInf, -kInf, -kInf};
    for (int i = 0; i < 3; ++i) {
        const DVec3 w = d3(v[i]) - frame_.origin;
        p[i][0] = dot(w, frame_.right);
        p[i][1] = dot(w, frame_.up);
        p[i][2] = dot(w, frame_.forward);
        lo[2] = std::min(lo[2], p[i][2]);
        hi[2] = std::max(hi[2], p[i][2]);
    }
    Aabb box;
    box.lo.z = below(lo[2] - margin_);
    box.hi.z = above(hi[2] + margin_);
    // A point area's image of a triangle in front of the eye is the triangle of its vertices'
    // images; a hit point within the margin of the triangle at depth z >= z_min - margin, on a
    // line within d of the eye, lies within (margin + d) (1 + |u|) / z of it in u and v. A
    // triangle nearer the eye than twice the margin, or behind it, may be met at any (u, v).
    // Every own ray's (x, y) lies within the extents, so x and y are cut to them: a triangle
    // that reaches beyond the window, or has no bounded image, gets a box no larger than it.
    const double ex = above(extent_x_), ey = above(extent_y_);
    const bool bounded = !radial_ || lo[2] > 2 * margin_;
    if (bounded) {
        const double largest = std::max(extent_x_, extent_y_) / depth_;  // of |u| and |v|
        // The tolerance twice over: own rays' distance from the eye is tested in float.
        const double m =
            radial_ ? depth_ * (margin_ + 2 * tolerance_) * (1 + largest) / (lo[2] - margin_) : margin_;
        for (int i = 0; i < 3; ++i) {
            const double x = radial_ ? depth_ * p[i][0] / p[i][2] : p[i][0];
            const double y = radial_ ? depth_ * p[i][1] / p[i][2] : p[i][1];
            lo[0] = std::min(lo[0], x - m);
            hi[0] = std::max(hi[0], x + m);
            lo[1] = std::min(lo[1], y - m);
            hi[1] = std::max(hi[1], y + m);
        }
    }
    box.lo.x = bounded ? below(std::clamp(lo[0], -ex, ex)) : float(-ex);
    box.lo.y = bounded ? below(std::clamp(lo[1], -ey, ey)) : float(-ey);
    box.hi.x = bounded ? above(std::clamp(hi[0], -ex, ex)) : float(ex);
    box.hi.y = bounded ? above(std::clamp(hi[1], -ey, ey)) : float(ey);
    return box;
}

SpaceBvh::SpaceBvh(const RaySpace& space, std::span<const Triangle> triangles, std::span<const std::uint32_t> faces,
                   const BuildParams& params, int threads, SpaceLayout layout)
    : space_(space), layout_(layout) {
    if (layout == SpaceLayout::grid) {
        build_grid(triangles, faces, threads);
        return;
    }
    // The triangles as a mesh of their own (three vertices each); its face i is faces[i].
    std::vector<Vec3> vertices;
    vertices.reserve(3 * triangles.size());
    std::vector<Face> own(triangles.size());
    for (std::size_t i = 0; i < triangles.size(); ++i) {
        vertices.insert(vertices.end(), {triangles[i].v0, triangles[i].v1, triangles[i].v2});
        own[i] = {std::uint32_t(3 * i), std::uint32_t(3 * i + 1), std::uint32_t(3 * i + 2)};
    }
    BuildParams p = params;
    p.heuristic = Heuristic::sah;
    if (p.orientation == Orientation::facing) p.orientation = Orientation::all;  // SPFH needs the area
    p.width = params.width == 8 ? 8 : 4;
    p.spatial_splits = false;
    p.paper_splits = false;
    p.paper_probability = false;
    const Mesh mesh{vertices, own};
    tree_.reset(new TriangleBvh(mesh, p, threads, nullptr, nullptr, std::nullopt, nullptr, nullptr, &space_));
    tree_->renumber_faces(faces);  // hits name the faces the triangles are
}

void SpaceBvh::build_grid(std::span<const Triangle> triangles, std::span<const std::uint32_t> faces, int threads) {
    tree_.reset(new TriangleBvh());  // only its packets_ are used
    const std::size_t n = triangles.size();
    std::vector<Aabb> boxes(n);
    Aabb all;
    for (std::size_t i = 0; i < n; ++i) {
        boxes[i] = space_.bounds(triangles[i]);
        all.extend(boxes[i]);
    }
    Grid& g = grid_;
    g.nx = g.ny = 1;
    if (n > 0) {
        g.x0 = all.lo.x;
        g.y0 = all.lo.y;
        const double wx = std::max(double(all.hi.x) - all.lo.x, 1e-30);
        const double wy = std::max(double(all.hi.y) - all.lo.y, 1e-30);
        // Cells of about the window's aspect; their number lowered while the triangles would fill
        // more than kCellsPerTriangle cells each.
        constexpr int kMaxCells = 1024;  // a side
        for (double cells = std::max(1.0, double(n) / kTrianglesPerCell);; cells /= 2) {
            g.nx = std::clamp(int(std::sqrt(cells * wx / wy)), 1, kMaxCells);
            g.ny = std::clamp(int(cells / g.nx), 1, kMaxCells);
            g.sx = float(g.nx / wx);
            g.sy = float(g.ny / wy);
            double entries = 0;
            for (const Aabb& b : boxes)
                entries += double(Grid::at(b.hi.x, g.x0, g.sx, g.nx) - Grid::at(b.lo.x, g.x0, g.sx, g.nx) + 1) *
                           double(Grid::at(b.hi.y, g.y0, g.sy, g.ny) - Grid::at(b.lo.y, g.y0, g.sy, g.ny) + 1);
            if (entries <= kCellsPerTriangle * double(n) || cells <= 1) break;
        }
    }
    // Each cell's triangles (a counting sort), in order of near depth (then index: the same
    // grid on every run).
    const std::size_t cells = std::size_t(g.nx) * std::size_t(g.ny);
    std::vector<std::uint32_t> first(cells + 1, 0);
    const auto each_cell = [&](const Aabb& b, const auto& f) {
        for (int y = Grid::at(b.lo.y, g.y0, g.sy, g.ny), y1 = Grid::at(b.hi.y, g.y0, g.sy, g.ny); y <= y1; ++y)
            for (int x = Grid::at(b.lo.x, g.x0, g.sx, g.nx), x1 = Grid::at(b.hi.x, g.x0, g.sx, g.nx); x <= x1; ++x)
                f(std::size_t(y) * std::size_t(g.nx) + std::size_t(x));
    };
    for (const Aabb& b : boxes) each_cell(b, [&](std::size_t c) { ++first[c + 1]; });
    for (std::size_t c = 0; c < cells; ++c) first[c + 1] += first[c];
    std::vector<std::uint32_t> entries(first[cells]), at(first.begin(), first.end() - 1);
    for (std::size_t i = 0; i < n; ++i)
        each_cell(boxes[i], [&](std::size_t c) { entries[at[c]++] = std::uint32_t(i); });
    g.start.assign(cells + 1, 0);
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256), [&](const auto& r) {
            for (std::size_t c = r.begin(); c < r.end(); ++c) {
                const auto nearer = [&](std::uint32_t a, std::uint32_t b) {
                    return boxes[a].lo.z < boxes[b].lo.z || (boxes[a].lo.z == boxes[b].lo.z && a < b);
                };
                std::sort(entries.begin() + first[c], entries.begin() + first[c + 1], nearer);
                g.start[c + 1] = (first[c + 1] - first[c] + TrianglePacket::kLanes - 1) / TrianglePacket::kLanes;
            }
        });
    });
    for (std::size_t c = 0; c < cells; ++c) g.start[c + 1] += g.start[c];
    // Packets of four consecutive triangles of a cell (unused lanes last: prim -1).
    auto& packets = tree_->packets_;
    packets.resize(g.start[cells]);
    g.near.resize(packets.size());
    g.count.resize(packets.size());
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256), [&](const auto& r) {
            for (std::size_t c = r.begin(); c < r.end(); ++c) {
                std::uint32_t k = g.start[c];
                for (std::uint32_t e = first[c]; e < first[c + 1]; e += TrianglePacket::kLanes, ++k) {
                    const std::uint32_t used = std::min<std::uint32_t>(TrianglePacket::kLanes, first[c + 1] - e);
                    TrianglePacket& p = packets[k];
                    for (int lane = 0; lane < TrianglePacket::kLanes; ++lane) {
                        const bool in = std::uint32_t(lane) < used;
                        const std::uint32_t i = entries[e + (in ? std::uint32_t(lane) : 0)];
                        const Vec3 v[3] = {triangles[i].v0, triangles[i].v1, triangles[i].v2};
                        for (int j = 0; j < 3; ++j)
                            for (int a = 0; a < 3; ++a) p.v[j][a][lane] = in ? v[j][a] : 0.0f;
                        p.prim[lane] = in ? std::int32_t(faces[i]) : -1;
                    }
                    g.near[k] = boxes[entries[e]].lo.z;
                    g.count[k] = std::uint8_t(used);
                }
            }
        });
    });
}

}  // namespace bvhlab
