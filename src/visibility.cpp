#include "bvhlab/visibility.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <string>

#include "bvhlab/errors.h"
#include "bvhlab/lanes.h"
#include "parallel.h"

namespace bvhlab {

namespace {
constexpr int kCellLanes = 8;  // cells a `reach` step tests
}  // namespace

Visibility::Visibility(const InfluenceArea& area, const TriangleBvh& bvh, int resolution, int threads)
    : area_(&area), resolution_(resolution) {
    if (resolution < 1 || resolution > 2048)
        throw ParameterError("visibility resolution must be in [1, 2048], got " + std::to_string(resolution));
    const std::size_t cells = std::size_t(resolution) * std::size_t(resolution);
    cell_w_ = 2 * area.half_width() / resolution;
    cell_h_ = 2 * area.half_height() / resolution;
    const std::size_t padded = cells + kCellLanes;  // `reach` reads up to kCellLanes - 1 cells past the last
    for (int k = 0; k < 3; ++k) {
        cell_rays_.org[k].resize(padded);
        cell_rays_.inv[k].resize(padded);
        cell_rays_.inv_far[k].resize(padded);
        cell_rays_.negative[k].resize(padded);
    }
    cell_rays_.far.resize(padded);
    std::vector<double> dir_length(cells);  // for the tiles
    depth_.resize(cells);
    weight_.resize(cells);
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256), [&](const auto& r) {
            for (std::size_t c = r.begin(); c < r.end(); ++c) {
                const auto [x0, y0] = cell_corner(c);
                const Ray ray = cell_ray(c);
                const BoxRay box_ray(ray);
                for (int k = 0; k < 3; ++k) {
                    cell_rays_.org[k][c] = box_ray.org[k];
                    cell_rays_.inv[k][c] = box_ray.inv_dir[k];
                    cell_rays_.inv_far[k][c] = box_ray.inv_dir_far[k];
                    cell_rays_.negative[k][c] = -std::int32_t(box_ray.near_index[k] != k);
                }
                weight_[c] = area.measure({{x0, y0}, {x0 + cell_w_, y0}, {x0 + cell_w_, y0 + cell_h_}, {x0, y0 + cell_h_}});
                NoStats none;
                const Hit hit = bvh.intersect<Mode::closest>(ray, none);
                depth_[c] = hit.found() ? hit.t : ray.tmax;
                cell_rays_.far[c] = BoxRay::far_distance(depth_[c]);
                dir_length[c] = std::sqrt(double(ray.dir.x) * ray.dir.x + double(ray.dir.y) * ray.dir.y +
                                          double(ray.dir.z) * ray.dir.z);
            }
        });
    });
    tiles_per_row_ = (resolution + kTile - 1) / kTile;
    tiles_.resize(std::size_t(tiles_per_row_) * std::size_t(tiles_per_row_));
    for (std::size_t c = 0; c < cells; ++c) {
        const std::size_t i = c % std::size_t(resolution), j = c / std::size_t(resolution);
        Tile& t = tiles_[(j / kTile) * std::size_t(tiles_per_row_) + i / kTile];
        for (int k = 0; k < 3; ++k) {
            t.org_lo[k] = std::min(t.org_lo[k], cell_rays_.org[k][c]);
            t.org_hi[k] = std::max(t.org_hi[k], cell_rays_.org[k][c]);
        }
        t.dir_max = std::max(t.dir_max, dir_length[c]);
        t.far_max = std::max(t.far_max, cell_rays_.far[c]);
    }
}

bool Visibility::out_of_reach(const Tile& t, const Aabb& box) {
    // A ray from o that the box test lets in has, on every axis, its origin short of the slab's
    // far side, so its entry distance is at least the origin's distance to the slab over |d|
    // on each axis: at least g / |d|, g the largest such gap (the box's L-infinity distance to
    // o, no less than to the tile's origins). The test's rounded entry distance is within a few
    // float steps of it (relative), and its exit no farther than the segment's end: a margin of
    // 1e-5 covers the rounding, so a skipped tile holds no cell the test counts.
    double gap = 0;
    for (int k = 0; k < 3; ++k)
        gap = std::max({gap, double(box.lo[k]) - t.org_hi[k], double(t.org_lo[k]) - box.hi[k]});
    return gap * (1 - 1e-5) > double(t.far_max) * t.dir_max;
}

Point2 Visibility::cell_corner(std::size_t c) const {
    const std::size_t n = std::size_t(resolution_);
    return {-area_->half_width() + double(c % n) * cell_w_, -area_->half_height() + double(c / n) * cell_h_};
}

Ray Visibility::cell_ray(std::size_t c) const {
    const Point2 corner = cell_corner(c);
    return area_->ray_through({corner.x + cell_w_ / 2, corner.y + cell_h_ / 2});
}

std::vector<Ray> Visibility::rays() const {
    std::vector<Ray> out(depth_.size());
    for (std::size_t c = 0; c < out.size(); ++c) out[c] = cell_ray(c);
    return out;
}

Visibility::Visibility(const InfluenceArea& area, const Mesh& mesh, int resolution, int threads)
    : Visibility(area, TriangleBvh(mesh, BuildParams{}, threads), resolution, threads) {}

double Visibility::traced_cost(const TriangleBvh& bvh, Mode mode, const CostConstants& costs, int threads) const {
    const std::vector<Ray> cells = rays();
    std::vector<Hit> hits(cells.size());
    std::vector<TraversalStats> stats(cells.size());
    bvh.intersect(cells, mode, hits, stats, {}, threads);
    double cost = 0;
    for (std::size_t c = 0; c < cells.size(); ++c) cost += weight_[c] * stats[c].cost(costs);
    return cost;
}

double Visibility::reach(const Aabb& box) const {
    // Only the cells of the box's projection onto the window can have rays that meet it (a
    // cell's ray crosses the window at the cell's centre), one cell more each way for rounding.
    const Polygon shadow = area_->projected_polygon(box, true);
    if (shadow.empty()) return 0;
    double x_lo = kInf, x_hi = -kInf, y_lo = kInf, y_hi = -kInf;
    for (const Point2& p : shadow) {
        x_lo = std::min(x_lo, p.x);
        x_hi = std::max(x_hi, p.x);
        y_lo = std::min(y_lo, p.y);
        y_hi = std::max(y_hi, p.y);
    }
    const auto cell = [&](double v, double half, double size) {
        return std::clamp(int(std::floor((v + half) / size)), 0, resolution_ - 1);
    };
    const int i0 = std::max(0, cell(x_lo, area_->half_width(), cell_w_) - 1);
    const int i1 = std::min(resolution_ - 1, cell(x_hi, area_->half_width(), cell_w_) + 1);
    const int j0 = std::max(0, cell(y_lo, area_->half_height(), cell_h_) - 1);
    const int j1 = std::min(resolution_ - 1, cell(y_hi, area_->half_height(), cell_h_) + 1);
    // Eight cells of a row at once: lane for lane BoxRay::enter(box, 0, depth)'s arithmetic (tmin
    // 0: ray_through's segments start at 0), so the cells counted are those the scalar test
    // counts, added in the same order.
    using F = Lanes<kCellLanes>::F;
    using I = Lanes<kCellLanes>::I;
    const CellRays& cr = cell_rays_;
    F lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
        lo[k] = splat<kCellLanes>(box.lo[k]);
        hi[k] = splat<kCellLanes>(box.hi[k]);
    }
    I lane;
    for (int l = 0; l < kCellLanes; ++l) lane[l] = l;
    const F zero = splat<kCellLanes>(0.0f), inf = splat<kCellLanes>(kInf);
    // The tiles under the box that no cell ray of theirs can reach it through (hidden behind
    // their first hits, or simply far from it), found first, so that the cells are still added
    // row by row.
    const int ti0 = i0 / kTile, ti1 = i1 / kTile, tj0 = j0 / kTile, tj1 = j1 / kTile;
    const int tile_columns = ti1 - ti0 + 1;
    thread_local std::vector<unsigned char> skipped;
    skipped.resize(std::size_t(tile_columns) * std::size_t(tj1 - tj0 + 1));
    for (int tj = tj0; tj <= tj1; ++tj)
        for (int ti = ti0; ti <= ti1; ++ti)
            skipped[std::size_t(tj - tj0) * std::size_t(tile_columns) + std::size_t(ti - ti0)] =
                out_of_reach(tiles_[std::size_t(tj) * std::size_t(tiles_per_row_) + std::size_t(ti)], box);
    static_assert(kTile == kCellLanes, "a row of a tile is one step of lanes");
    double reached = 0;
    for (int j = j0; j <= j1; ++j) {
        const std::size_t row = std::size_t(j) * std::size_t(resolution_);
        const unsigned char* skip_row = &skipped[std::size_t(j / kTile - tj0) * std::size_t(tile_columns)];
        for (int ti = ti0; ti <= ti1; ++ti) {
            if (skip_row[ti - ti0]) continue;
            const int i = ti * kTile;
            const std::size_t c = row + std::size_t(i);
            F t0 = zero, t1 = load_lanes<kCellLanes>(&cr.far[c]);
            for (int k = 0; k < 3; ++k) {
                I negative;
                std::memcpy(&negative, &cr.negative[k][c], sizeof(negative));
                const F org = load_lanes<kCellLanes>(&cr.org[k][c]);
                const F tn = ((negative ? hi[k] : lo[k]) - org) * load_lanes<kCellLanes>(&cr.inv[k][c]);
                const F tf = ((negative ? lo[k] : hi[k]) - org) * load_lanes<kCellLanes>(&cr.inv_far[k][c]);
                t0 = tn > t0 ? tn : t0;  // a NaN tn keeps t0
                t1 = tf < t1 ? tf : t1;  // a NaN tf keeps t1
            }
            const I in_row = (lane >= I{} + (i0 - i)) & (lane <= I{} + (i1 - i));
            unsigned met = mask_bits<kCellLanes>((t0 <= t1) & (t0 != inf) & in_row);
            for (; met != 0; met &= met - 1) reached += weight_[c + std::size_t(std::countr_zero(met))];
        }
    }
    return reached;
}

}  // namespace bvhlab
