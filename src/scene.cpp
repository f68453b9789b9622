#include "bvhlab/scene.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <array>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

#include "parallel.h"

namespace bvhlab {
namespace {

void add(TraversalStats& into, const TraversalStats& s) {
    into.box_tests += s.box_tests;
    into.triangle_tests += s.triangle_tests;
    into.interior_visits += s.interior_visits;
    into.leaf_visits += s.leaf_visits;
}
void add(TraversalStats&, const NoStats&) {}

// Where the ray's line leaves the volume (t_out) and, when `entry` is asked for, where it
// enters it (t_in).
void clip(const InfluenceArea& area, const Ray& ray, bool entry, double& t_in, double& t_out) {
    t_in = -kInf;
    t_out = kInf;
    for (const HalfSpace& h : area.planes()) {
        const double nd = h.normal.x * ray.dir.x + h.normal.y * ray.dir.y + h.normal.z * ray.dir.z;
        if (nd == 0 || (nd < 0 && !entry)) continue;
        const double gap = h.offset - (h.normal.x * ray.org.x + h.normal.y * ray.org.y + h.normal.z * ray.org.z);
        if (nd > 0) t_out = std::min(t_out, gap / nd);
        else t_in = std::max(t_in, gap / nd);
    }
}

}  // namespace

Scene::Scene(const Mesh& mesh, std::span<const InfluenceArea* const> areas, const SceneParams& params, int threads,
             std::span<BuildObserver* const> local_observers)
    : areas_(areas.begin(), areas.end()), params_(params) {
    mesh.validate();
    if (!local_observers.empty() && local_observers.size() != areas.size())
        throw std::invalid_argument("Scene: give one local observer per area, or none");
    if (!(params.affinity_deg >= 0 && params.affinity_deg <= 180))
        throw std::invalid_argument("scene parameter 'affinity_deg' must be in [0, 180], got " +
                                    std::to_string(params.affinity_deg));
    cos_tolerance_ = std::cos(params.affinity_deg * std::numbers::pi / 180);
    global_ = std::make_unique<TriangleBvh>(mesh, params.global, threads);
    const Aabb bounds = global_->bvh().empty() ? Aabb{} : global_->bvh().nodes[0].bounds();
    // Rays sampled on a volume's boundary (a plane area's rectangle, a point area's near
    // plane) have origins rounded to float: a point within `tolerance` of a volume counts as
    // in it. Each local BVH also holds the triangles within `reach` of its volume, a hundred
    // times more, so that neither this nor the rounding of where a ray leaves the volume ever
    // decides an answer.
    double magnitude = 0;
    for (int k = 0; k < 3; ++k) magnitude = std::max({magnitude, std::fabs(double(bounds.lo[k])), std::fabs(double(bounds.hi[k]))});
    scale_ = bounds.empty() ? 1.0 : double(length(bounds.extent())) + magnitude;
    tolerance_ = 4e-7 * scale_;
    const double reach = 100 * tolerance_;
    for (std::size_t i = 0; i < areas_.size(); ++i) {
        const InfluenceArea& a = *areas_[i];
        if (bounds.empty() || !a.meets(bounds))
            throw std::invalid_argument("area " + std::to_string(i) + " lies outside the scene's bounds");
        std::vector<std::uint32_t> faces;
        for (std::size_t f = 0; f < mesh.faces.size(); ++f)
            if (a.meets(mesh.triangle(f), reach)) faces.push_back(std::uint32_t(f));
        // An area whose volume meets no triangle has no local BVH: its rays go on to the global one.
        BuildObserver* observer = local_observers.empty() ? nullptr : local_observers[i];
        locals_.push_back(faces.empty() ? nullptr
                                        : std::make_unique<TriangleBvh>(mesh, params.local, threads, &a, observer,
                                                                        std::span<const std::uint32_t>(faces)));
    }
    IndexParams index_params = params.index_params;
    index_params.tolerance = tolerance_;
    index_ = make_index(params.index, areas_, index_params);
}

std::int32_t Scene::affine_area(const Ray& ray, LookupStats& lookup) const {
    // Room for every area: on the stack for the usual few.
    std::array<std::uint32_t, 32> inline_room;
    std::vector<std::uint32_t> heap_room(areas_.size() > inline_room.size() ? areas_.size() : 0);
    std::uint32_t* candidates = heap_room.empty() ? inline_room.data() : heap_room.data();
    const std::size_t count = index_->lookup(ray.org, candidates, lookup);
    if (count == 0) return -1;
    const double len = std::sqrt(double(ray.dir.x) * ray.dir.x + double(ray.dir.y) * ray.dir.y +
                                 double(ray.dir.z) * ray.dir.z);
    for (std::size_t k = 0; k < count; ++k) {
        const std::uint32_t i = candidates[k];
        const Vec3 v = areas_[i]->direction_at(ray.org);
        const double c = double(v.x) * ray.dir.x + double(v.y) * ray.dir.y + double(v.z) * ray.dir.z;
        if (params_.compat_paper ? std::fabs(c) > 0.99 * len : c >= cos_tolerance_ * len) return std::int32_t(i);
    }
    return -1;
}

template <Mode mode>
Hit Scene::trace(const Ray& ray, SceneRayStats* stats) const {
    if (stats) return trace<mode, TraversalStats>(ray, *stats);
    SceneRayStats unused;
    return trace<mode, NoStats>(ray, unused);
}

template <Mode mode, class Counter>
Hit Scene::trace(const Ray& ray, SceneRayStats& s) const {
    s = {};
    s.area = affine_area(ray, s.lookup);
    // One piece [t0, t1] of the segment in one BVH (none: no local BVH), counted into `into`.
    auto piece = [&](const TriangleBvh* bvh, float t0, float t1, TraversalStats& into) {
        if (!bvh) return Hit{};
        Ray r = ray;
        r.tmin = t0;
        r.tmax = t1;
        Counter t;
        const Hit h = bvh->intersect<mode>(r, t);
        add(into, t);
        return h;
    };
    auto global = [&](float t0, float t1) { return piece(global_.get(), t0, t1, s.fallback); };
    if (s.area < 0) return global(ray.tmin, ray.tmax);
    const TriangleBvh* local = locals_[std::size_t(s.area)].get();
    auto local_hit = [&](float t0, float t1) { return piece(local, t0, t1, s.local); };
    if (params_.compat_paper) {
        const Hit h = local_hit(ray.tmin, ray.tmax);
        if (h.found()) {
            s.resolved_locally = true;
            return h;
        }
        return global(ray.tmin, ray.tmax);
    }

    // While the ray is in the volume, and a little beyond (half the reach the local BVH was
    // given: far more than any rounding of t_in and t_out), the local BVH holds every
    // triangle the ray can meet.
    double t_in, t_out;
    clip(*areas_[std::size_t(s.area)], ray, ray.tmin < 0, t_in, t_out);
    const double margin = 50 * tolerance_ / length(ray.dir);
    // The origin is in the volume, so a segment from tmin >= 0 starts inside it; only a
    // negative tmin can reach back to a part before the volume.
    const bool before = ray.tmin < 0 && ray.tmin < t_in - margin;
    const double in = before ? t_in - margin : double(ray.tmin);
    const double out = std::min<double>(ray.tmax, t_out + margin);
    Hit hit;
    if (before) {  // the global BVH first, on the part before the volume
        hit = global(ray.tmin, float(std::min<double>(in, ray.tmax)));
        if (hit.found()) return hit;
    }
    const float a = float(std::max<double>(ray.tmin, in)), b = float(std::min<double>(ray.tmax, out));
    if (a <= b) {
        hit = local_hit(a, b);
        if (hit.found()) {
            s.resolved_locally = !before;
            return hit;
        }
    }
    const float rest = std::max(a, b);
    if (rest < ray.tmax) {
        // Nothing is left to trace when the rest of the segment misses the scene's bounds.
        s.local.box(1);
        const BoxRay box_ray(ray);
        if (!global_->bvh().empty() && box_ray.enter(global_->bvh().nodes[0].box(), rest, ray.tmax) != kInf) {
            hit = global(rest, ray.tmax);
            return hit;
        }
    }
    s.resolved_locally = !before;
    return hit;
}

template Hit Scene::trace<Mode::closest>(const Ray&, SceneRayStats*) const;
template Hit Scene::trace<Mode::any>(const Ray&, SceneRayStats*) const;
template Hit Scene::trace<Mode::all>(const Ray&, SceneRayStats*) const;

void Scene::trace(std::span<const Ray> rays, Mode mode, std::span<Hit> hits, std::span<SceneRayStats> stats,
                  std::span<TraversalStats> global_stats, int threads) const {
    if (hits.size() != rays.size() || (!stats.empty() && stats.size() != rays.size()) ||
        (!global_stats.empty() && global_stats.size() != rays.size()))
        throw std::invalid_argument("Scene::trace: output arrays must be as long as the ray batch");
    validate_rays(rays);
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 256), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                SceneRayStats* s = stats.empty() ? nullptr : &stats[i];
                TraversalStats* g = global_stats.empty() ? nullptr : &(global_stats[i] = {});
                switch (mode) {
                    case Mode::closest:
                        hits[i] = trace<Mode::closest>(rays[i], s);
                        if (g) (void)global_->intersect<Mode::closest>(rays[i], *g);
                        break;
                    case Mode::any:
                        hits[i] = trace<Mode::any>(rays[i], s);
                        if (g) (void)global_->intersect<Mode::any>(rays[i], *g);
                        break;
                    case Mode::all:
                        hits[i] = trace<Mode::all>(rays[i], s);
                        if (g) (void)global_->intersect<Mode::all>(rays[i], *g);
                        break;
                }
            }
        });
    });
}

}  // namespace bvhlab
