#include "bvhlab/visibility.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "bvhlab/errors.h"
#include "parallel.h"

namespace bvhlab {

Visibility::Visibility(const InfluenceArea& area, const TriangleBvh& bvh, int resolution, int threads)
    : area_(&area), resolution_(resolution) {
    if (resolution < 1 || resolution > 2048)
        throw ParameterError("visibility resolution must be in [1, 2048], got " + std::to_string(resolution));
    const std::size_t cells = std::size_t(resolution) * std::size_t(resolution);
    cell_w_ = 2 * area.half_width() / resolution;
    cell_h_ = 2 * area.half_height() / resolution;
    box_rays_.resize(cells, BoxRay(Ray{}));
    depth_.resize(cells);
    weight_.resize(cells);
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256), [&](const auto& r) {
            for (std::size_t c = r.begin(); c < r.end(); ++c) {
                const auto [x0, y0] = cell_corner(c);
                const Ray ray = cell_ray(c);
                box_rays_[c] = BoxRay(ray);
                weight_[c] = area.measure({{x0, y0}, {x0 + cell_w_, y0}, {x0 + cell_w_, y0 + cell_h_}, {x0, y0 + cell_h_}});
                NoStats none;
                const Hit hit = bvh.intersect<Mode::closest>(ray, none);
                depth_[c] = hit.found() ? hit.t : ray.tmax;
            }
        });
    });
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
    const float corners[8] = {box.lo.x, box.lo.y, box.lo.z, 0, box.hi.x, box.hi.y, box.hi.z, 0};
    double reached = 0;
    for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i) {
            const std::size_t c = std::size_t(j) * std::size_t(resolution_) + std::size_t(i);
            if (box_rays_[c].enter(corners, 0.0f, depth_[c]) != kInf) reached += weight_[c];  // tmin 0: ray_through
        }
    return reached;
}

}  // namespace bvhlab
