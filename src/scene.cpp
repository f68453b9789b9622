#include "bvhlab/scene.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>

#include "bvhlab/query_build.h"
#include "bvhlab/ray_order.h"
#include "bvhlab/visibility.h"
#include "parallel.h"
#include "scratch.h"

namespace bvhlab {
namespace {

void add(TraversalStats& into, const TraversalStats& s) {
    into.box_tests += s.box_tests;
    into.triangle_tests += s.triangle_tests;
    into.interior_visits += s.interior_visits;
    into.leaf_visits += s.leaf_visits;
}
void add(TraversalStats&, const NoStats&) {}

}  // namespace

Scene::Scene(const Mesh& mesh, std::span<const InfluenceArea* const> areas, const SceneParams& params, int threads,
             std::span<BuildObserver* const> local_observers)
    : areas_(areas.begin(), areas.end()), params_(params) {
    mesh.validate();
    if (!local_observers.empty() && local_observers.size() != areas.size())
        throw std::invalid_argument("Scene: give one local observer per area, or none");
    if (!(params.affinity_deg >= 0 && params.affinity_deg <= 180))
        throw ParameterError("scene parameter 'affinity_deg' must be in [0, 180], got " +
                                    std::to_string(params.affinity_deg));
    if (params.local_query != Mode::all && params.local.heuristic != Heuristic::pah)
        throw ParameterError(std::string("scene: local trees built for ") + kModeNames[std::size_t(params.local_query)] +
                             " hits take the area's P and P_reach, which needs heuristic 'pah'");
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
    tolerance_ = kTolerance * scale_;
    const double reach = 100 * tolerance_;
    type_areas();
    if (params.paper_octree) paper_octree_ = std::make_unique<PaperOctree>(areas_, params.index_params.max_depth);
    for (std::size_t i = 0; i < areas_.size(); ++i) {
        const InfluenceArea& a = *areas_[i];
        if (bounds.empty() || !a.meets(bounds))
            throw AreaError("area " + std::to_string(i) + " lies outside the scene's bounds");
        // A point area's cap, between the eye and the near plane (its rays from the eye cross
        // it): every triangle whose box meets the cap's box, a superset.
        const bool point = std::find(eyes_.begin(), eyes_.end(), std::uint32_t(i)) != eyes_.end();
        Aabb cap;
        if (point) {
            const DVec3& eye = a.frame().origin;
            cap.extend(Vec3{float(eye.x), float(eye.y), float(eye.z)});
            for (int c = 0; c < 4; ++c) {  // the near face's corners (bit 4 clear)
                const DVec3& p = a.corners()[std::size_t(c)];
                cap.extend(Vec3{float(p.x), float(p.y), float(p.z)});
            }
            const Vec3 r{float(reach), float(reach), float(reach)};
            cap = {cap.lo - r, cap.hi + r};
        }
        std::vector<std::uint32_t> faces;
        if (paper_octree_) {
            faces = paper_octree_->select(mesh, std::uint32_t(i));
        } else {
            for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
                const Triangle tri = mesh.triangle(f);
                if (a.meets(tri, reach) || (point && tri.bounds().overlaps(cap))) faces.push_back(std::uint32_t(f));
            }
        }
        bool all = faces.size() == mesh.faces.size();
        for (std::size_t f = 0; all && f < mesh.faces.size(); ++f)
            for (const std::uint32_t v : mesh.faces[f]) all = all && a.contains(mesh.vertices[v]);
        holds_all_.push_back(all);
        // An area whose volume meets no triangle has no local BVH: its rays go on to the global one.
        BuildObserver* observer = local_observers.empty() ? nullptr : local_observers[i];
        if (faces.empty()) {
            locals_.push_back(nullptr);
            continue;
        }
        // For closest or any hits, the candidate the area's visibility through the global BVH
        // (what its rays meet first) predicts cheapest.
        if (params.local_query != Mode::all) {
            const Visibility visibility(a, *global_, params.visibility_resolution, threads);
            QueryTree built = build_for_query(mesh, params.local, params.local_query, a, visibility, threads,
                                              observer, std::span<const std::uint32_t>(faces));
            locals_.push_back(std::move(built.tree));
            local_choices_.resize(locals_.size());
            local_choices_.back() = built.choice;
            continue;
        }
        locals_.push_back(std::make_unique<TriangleBvh>(mesh, params.local, threads, &a, observer,
                                                        std::span<const std::uint32_t>(faces)));
    }
    survey_trees();
    make_space_trees(threads);
    IndexParams index_params = params.index_params;
    index_params.tolerance = tolerance_;
    index_ = make_index(params.index, areas_, index_params);
}

void Scene::survey_trees() {
    std::size_t bytes = global_->memory_bytes();
    for (const auto& local : locals_) bytes += local ? local->memory_bytes() : 0;
    // A plane area's rays share a direction: in coherent order they go as packets, which pays for
    // the sort whatever the trees' size.
    const bool parallel_rays =
        std::any_of(typed_.begin(), typed_.end(), [](const Typed& t) { return t.plane != nullptr; });
    sort_rays_ = bytes > params_.sort_above_bytes || parallel_rays;
    const std::vector<std::uint32_t>& all = global_->bvh().prim_ids;
    complete_.assign(areas_.size(), 0);
    for (std::size_t i = 0; i < areas_.size(); ++i) {
        if (!locals_[i]) continue;
        const std::vector<std::uint32_t>& held = locals_[i]->bvh().prim_ids;
        std::vector<char> in;
        for (const std::uint32_t f : held) {
            if (f >= in.size()) in.resize(std::size_t(f) + 1, 0);
            in[f] = 1;
        }
        complete_[i] = std::all_of(all.begin(), all.end(), [&](std::uint32_t f) { return f < in.size() && in[f]; });
    }
}

void Scene::make_space_trees(int threads) {
    // The ray-space structures: for each area a tree, for a point area a grid too, the cheaper
    // kept where it costs less than the local tree on a grid of the area's own rays (closest
    // hits). Tests are weighed by what they cost in instructions in these layouts (measured on
    // the bundled scenes): a box test of a wide node about kBoxWork, a triangle of a packet
    // about kTriangleWork (a ray-space box test, or a grid's look-up, taken as dear as a world
    // one, though it is cheaper). On the bundled and the paper's scenes a plane area's packets
    // through the local tree ran 1.0-1.5x faster than its rays alone through a ray-space tree of
    // the same cost (docs/coherent.md): a plane area's ray-space tree must cost under
    // kPlaneSpaceShare of it.
    constexpr double kPlaneSpaceShare = 0.85, kBoxWork = 8, kTriangleWork = 25;
    spaces_.clear();
    spaces_.resize(areas_.size());
    whole_own_.clear();
    if (params_.compat_paper) return;
    // A complete plane area's rays of its own direction need no ray-space structure to be traced
    // whole: their packets go through its local tree.
    const auto whole_own = [&] {
        for (std::uint32_t i = 0; i < areas_.size(); ++i)
            if (complete_[i] && locals_[i] && (spaces_[i] || (typed_[i].plane && typed_[i].own_direction_affine)))
                whole_own_.push_back(i);
    };
    if (params_.ray_space == RaySpaceTrees::off) return whole_own();
    const Aabb bounds = global_->bvh().empty() ? Aabb{} : global_->bvh().nodes[0].bounds();
    const auto cost = [](const TraversalStats& s) {
        return kBoxWork * s.box_tests + kTriangleWork * s.triangle_tests;
    };
    for (std::size_t i = 0; i < areas_.size(); ++i) {
        if (!locals_[i]) continue;
        const std::optional<RaySpace> space = RaySpace::of(*areas_[i], bounds, tolerance_);
        if (!space) continue;
        std::vector<Triangle> triangles;
        std::vector<std::uint32_t> faces;
        locals_[i]->held_triangles(triangles, faces);
        // Grids only for point areas: a plane area's rays through a grid, one by one, measured
        // slower than its packets through the local tree on Cottage and WoodScene (docs/coherent.md).
        const int layouts = typed_[i].plane ? 1 : 2;
        std::unique_ptr<SpaceBvh> made[2];
        for (int k = 0; k < layouts; ++k)
            made[k] = std::make_unique<SpaceBvh>(*space, triangles, faces, params_.local, threads, SpaceLayout(k));
        const InfluenceArea& area = *areas_[i];
        constexpr int kGrid = 64;
        double local_cost = 0, space_cost[2] = {0, 0};
        for (int y = 0; y < kGrid; ++y) {
            for (int x = 0; x < kGrid; ++x) {
                const Point2 w{((x + 0.5) / kGrid * 2 - 1) * area.half_width(),
                               ((y + 0.5) / kGrid * 2 - 1) * area.half_height()};
                const Ray ray = area.ray_through(w);
                SpaceRay own;
                if (!space->own(ray, own)) continue;
                TraversalStats a;
                (void)locals_[i]->intersect<Mode::closest>(ray, a);
                local_cost += cost(a);
                for (int k = 0; k < layouts; ++k) {
                    TraversalStats b;
                    (void)made[k]->intersect<Mode::closest>(ray, own, b);
                    space_cost[k] += cost(b);
                }
            }
        }
        // A plane area's rays go through its local tree as packets, and through a ray-space
        // structure alone: there it must save more than the packets do.
        const int best = layouts == 2 && space_cost[1] < space_cost[0] ? 1 : 0;
        if (params_.ray_space == RaySpaceTrees::always ||
            space_cost[best] < (typed_[i].plane ? kPlaneSpaceShare : 1.0) * local_cost)
            spaces_[i] = std::move(made[best]);
    }
    whole_own();
}

std::int32_t Scene::affine_area(const Ray& ray, LookupStats& lookup) const {
    if (paper_octree_) return affine_area_directly(ray);
    // Room for every area: on the stack for the usual few.
    std::array<std::uint32_t, 32> inline_room;
    std::vector<std::uint32_t> heap_room(areas_.size() > inline_room.size() ? areas_.size() : 0);
    std::uint32_t* candidates = heap_room.empty() ? inline_room.data() : heap_room.data();
    const std::size_t count = index_->lookup(ray.org, candidates, lookup);
    std::int32_t found = -1;
    for (std::size_t k = 0; k < count && found < 0; ++k)
        if (affine_to(ray, candidates[k])) found = std::int32_t(candidates[k]);
    lookup.volume_tests += std::uint32_t(eyes_.size());
    return eyes_.empty() ? found : eye_area_before(ray, found);
}

inline std::int32_t Scene::affine_area_directly(const Ray& ray, Gaps* gaps) const {
    if (paper_octree_) {  // the areas its cell lists, as the original found them
        for (const std::uint32_t i : paper_octree_->lookup(ray.org))
            if (affine_to(ray, i)) return std::int32_t(i);
        return -1;
    }
    // A ray from a point area's eye is its ray (eye_area_before's rule), asked of every eye
    // first: three comparisons each, where a volume test fails for such a ray.
    for (const std::uint32_t i : eyes_)
        if (typed_[i].point->from_eye(ray, tolerance_)) return std::int32_t(i);
    for (std::uint32_t i = 0; i < areas_.size(); ++i) {
        const Typed& t = typed_[i];
        // InfluenceArea::contains(org, tolerance_), keeping the gaps for the plan.
        PlaneLanes::D g[2];
        if (!areas_[i]->plane_lanes().holds(ray.org, tolerance_, g)) continue;
        // A plane area's own direction, to the bit, has its answer kept (typed_).
        if (t.plane && std::memcmp(&ray.dir, &t.direction, sizeof(Vec3)) == 0) {
            if (!t.own_direction_affine) continue;
        } else {
            if (!affine_to(ray, i)) continue;
        }
        if (gaps) *gaps = {std::int32_t(i), {g[0], g[1]}};
        return std::int32_t(i);
    }
    return -1;
}

void Scene::type_areas() {
    typed_.clear();
    eyes_.clear();
    for (std::size_t i = 0; i < areas_.size(); ++i) {
        Typed t{dynamic_cast<const PlaneArea*>(areas_[i]), dynamic_cast<const PointArea*>(areas_[i])};
        if (t.plane) {
            t.direction = t.plane->direction_at({});
            const Ray own{{}, 0.0f, t.direction, kInf};
            typed_.push_back(t);  // affine_to reads typed_
            typed_.back().own_direction_affine = affine_to(own, i);
        } else {
            typed_.push_back(t);
        }
        if (t.point) eyes_.push_back(std::uint32_t(i));
    }
}

std::int32_t Scene::eye_area_before(const Ray& ray, std::int32_t found) const {
    for (const std::uint32_t i : eyes_) {
        if (found >= 0 && std::int32_t(i) >= found) break;
        if (areas_[i]->from_eye(ray, tolerance_)) return std::int32_t(i);
    }
    return found;
}

template <Mode mode>
Hit Scene::trace(const Ray& ray, SceneRayStats* stats) const {
    if (stats) return trace<mode, TraversalStats>(ray, *stats);
    SceneRayStats unused;
    return trace<mode, NoStats>(ray, unused);
}

template <Mode mode, class Counter>
Hit Scene::piece(const TriangleBvh* bvh, const Ray& ray, float t0, float t1, TraversalStats& into) const {
    if (!bvh) return {};
    Ray r = ray;
    r.tmin = t0;
    r.tmax = t1;
    Counter t;
    const Hit h = bvh->intersect<mode>(r, t);
    add(into, t);
    return h;
}

inline Scene::Plan Scene::plan(const Ray& ray, std::size_t area, const Gaps* gaps) const {
    // A local BVH with every triangle answers the whole segment, whatever the volume.
    if (complete_[area]) return {double(ray.tmin), ray.tmin, ray.tmax, false};
    // While the ray is in the volume, and a little beyond (the margin, short of the reach the
    // local BVH was given and far more than any rounding of t_in and t_out), the local BVH
    // holds every triangle the ray can meet.
    using D = PlaneLanes::D;
    const PlaneLanes& lanes = areas_[area]->plane_lanes();
    // Per plane (lanes 6 and 7: no plane, along 0), in two halves of four: how far inside it
    // the origin lies, and the direction's slope against its normal.
    D gap[2], out[2], in[2];
    if (gaps && gaps->area == std::int32_t(area)) {
        gap[0] = gaps->half[0];
        gap[1] = gaps->half[1];
    } else {
        (void)lanes.holds(ray.org, 0, gap);
    }
    for (int h = 0; h < 2; ++h) {
        const D along = lanes.dot(ray.dir, h);
        const D t = gap[h] / along;
        out[h] = along > 0 ? t : PlaneLanes::splat(kInf);
        in[h] = along < 0 ? t : PlaneLanes::splat(-kInf);
    }
    // Where the ray's line leaves the volume (t_out: the planes it heads out of) and, for a
    // segment from behind the origin, where it enters it (t_in: the planes it heads into).
    const bool behind = ray.tmin < 0;
    const double t_out = PlaneLanes::min(out[0], out[1]);
    double t_in = behind ? PlaneLanes::max(in[0], in[1]) : -kInf;
    // Outside a plane by more than the tolerance: a ray from a point area's eye (only scenes with
    // point areas look; any other affine ray starts in the volume).
    const bool outside =
        !eyes_.empty() && (PlaneLanes::bits(gap[0] < -tolerance_) | PlaneLanes::bits(gap[1] < -tolerance_)) != 0;
    // 50 tolerances along the ray, by the largest component rather than the length (no square
    // root): between 50 and 50 sqrt(3) < 100 tolerances, inside the reach the local BVH holds.
    const double margin =
        50 * tolerance_ / std::max({std::fabs(ray.dir.x), std::fabs(ray.dir.y), std::fabs(ray.dir.z)});
    Plan p;
    // The origin is in the volume, so a segment from tmin >= 0 starts inside it; only a
    // negative tmin can reach back to a part before the volume. From the eye, the local BVH
    // holds what lies before the near plane too: only a part behind the eye is before.
    if (outside) t_in = 0;
    p.before = behind && ray.tmin < t_in - margin;
    p.in = p.before ? t_in - margin : double(ray.tmin);
    const double out_end = std::min<double>(ray.tmax, t_out + margin);
    p.a = float(std::max<double>(ray.tmin, p.in));
    p.b = float(std::min<double>(ray.tmax, out_end));
    return p;
}

template <Mode mode, class Counter>
Hit Scene::after_local(const Ray& ray, std::size_t area, const Plan& p, SceneRayStats& s) const {
    const float rest = std::max(p.a, p.b);
    // A hit in the volume lies within the local part (the margin dwarfs any rounding of where
    // the ray leaves the volume, or of the hit's t).
    if (rest < ray.tmax && !holds_all_[area]) {
        // Nothing is left to trace when the rest of the segment misses the scene's bounds.
        s.local.box(1);
        const BoxRay box_ray(ray);
        if (!global_->bvh().empty() && box_ray.enter(global_->bvh().nodes[0].box(), rest, ray.tmax) != kInf)
            return piece<mode, Counter>(global_.get(), ray, rest, ray.tmax, s.fallback);
    }
    s.resolved_locally = !p.before;
    return {};
}

template <Mode mode, class Counter>
Hit Scene::trace(const Ray& ray, SceneRayStats& s) const {
    s = {};
    s.area = affine_area(ray, s.lookup);
    if (s.area < 0) return piece<mode, Counter>(global_.get(), ray, ray.tmin, ray.tmax, s.fallback);
    const TriangleBvh* local = locals_[std::size_t(s.area)].get();
    if (params_.compat_paper) {
        const Hit h = piece<mode, Counter>(local, ray, ray.tmin, ray.tmax, s.local);
        if (h.found()) {
            s.resolved_locally = true;
            return h;
        }
        return piece<mode, Counter>(global_.get(), ray, ray.tmin, ray.tmax, s.fallback);
    }
    const Plan p = plan(ray, std::size_t(s.area));
    if (p.before) {  // the global BVH first, on the part before the volume
        const Hit hit = piece<mode, Counter>(global_.get(), ray, ray.tmin, float(std::min<double>(p.in, ray.tmax)),
                                             s.fallback);
        if (hit.found()) return hit;
    }
    if (p.a <= p.b) {
        const Hit hit = piece<mode, Counter>(local, ray, p.a, p.b, s.local);
        if (hit.found()) {
            s.resolved_locally = !p.before;
            return hit;
        }
    }
    return after_local<mode, Counter>(ray, std::size_t(s.area), p, s);
}

template Hit Scene::trace<Mode::closest>(const Ray&, SceneRayStats*) const;
template Hit Scene::trace<Mode::any>(const Ray&, SceneRayStats*) const;
template Hit Scene::trace<Mode::all>(const Ray&, SceneRayStats*) const;

int Scene::classify(std::span<const Ray> rays, std::uint64_t* items, Part* parts, std::size_t& breaks) const {
    const std::size_t n = rays.size();
    // The key of a ray: its affine area (rays of no area last), then, for a batch that is sorted,
    // a Morton key of where it crosses the area's window, on a 256 by 256 grid (fine enough for
    // a few rays a cell). Rays of no area keep the caller's order.
    const int area_bits = std::bit_width(areas_.size());
    const int window_bits = sort_rays_ && area_bits + 16 <= 32 ? 16 : 0;
    const BitSpread spread(8, 2);
    std::atomic<bool> all_valid = true;
    std::atomic<std::size_t> all_breaks = 0;
    // For a few areas, testing each volume in turn is cheaper than any index's lookup (whose
    // answer it is: the areas whose volume holds the origin within the tolerance).
    const bool direct = areas_.size() <= kDirectAreas;
    // Window coordinates to grid cells: 128 cells a half width, from the centre.
    std::vector<Point2> cells_per_unit(areas_.size());
    for (std::size_t a = 0; a < areas_.size(); ++a)
        cells_per_unit[a] = {128 / areas_[a]->half_width(), 128 / areas_[a]->half_height()};
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 1024), [&](const auto& r) {
        bool valid = true;
        const Ray* in = rays.data();
        Part* out = parts;
        for (std::size_t i = r.begin(); i < r.end(); ++i) {
            // The rays are checked here, in the pass that reads them anyway.
            const Ray& ray = in[i];
            valid &= valid_ray(ray);
            out[i].a = std::numeric_limits<float>::quiet_NaN();
            out[i].space.dz = 0;
            // An own ray of an area whose local tree is complete goes to its ray-space structure
            // whole, or as a plane area's ray of its own direction (to the bit) to its local tree,
            // wherever it starts: no volume, affinity or plan to work out. (It may be affine to an
            // earlier area too; any tree that holds every triangle answers exactly.)
            std::int32_t a = -1;
            bool own = false;
            for (std::size_t k = 0; valid && k < whole_own_.size(); ++k) {
                const std::uint32_t w = whole_own_[k];
                const SpaceBvh* space = spaces_[w].get();
                if (space ? !space->space().own(ray, out[i].space)
                          : std::memcmp(&ray.dir, &typed_[w].direction, sizeof(Vec3)) != 0)
                    continue;
                a = std::int32_t(w);
                own = space != nullptr;
                out[i].a = ray.tmin;
                out[i].b = ray.tmax;
                break;
            }
            if (a < 0) {
                LookupStats lookup;
                Gaps gaps;
                a = !valid ? -1 : direct ? affine_area_directly(ray, &gaps) : affine_area(ray, lookup);
                if (a < 0) {
                    items[i] = std::uint64_t(areas_.size()) << (32 + window_bits) | i;
                    continue;
                }
                if (locals_[std::size_t(a)] && !params_.compat_paper) {
                    const Plan p = plan(ray, std::size_t(a), &gaps);
                    if (!p.before) {
                        out[i].a = p.a;
                        out[i].b = p.b;
                        const SpaceBvh* space = spaces_[std::size_t(a)].get();
                        own = space && space->space().own(ray, out[i].space);
                    }
                }
            }
            const SpaceBvh* space = spaces_[std::size_t(a)].get();
            if (!window_bits) {
                items[i] = std::uint64_t(a) << 32 | i;
                continue;
            }
            // An own ray's window point is its ray-space position, scaled.
            const double per_unit = own ? space->space().window_per_unit() : 0;
            const Point2 w = own ? Point2{out[i].space.x * per_unit, out[i].space.y * per_unit}
                                 : window_point(ray, std::size_t(a));
            const Point2& scale = cells_per_unit[std::size_t(a)];
            const auto cell = [](double x, double per_unit) {
                const double f = x * per_unit + 128;
                return f >= 0 && f < 256 ? std::uint32_t(f) : f >= 256 ? 255u : 0u;  // NaN: 0
            };
            const std::uint32_t m = spread(cell(w.x, scale.x)) | spread(cell(w.y, scale.y)) << 1;
            items[i] = std::uint64_t(std::uint32_t(a) << window_bits | m) << 32 | i;
        }
        // Where the order leaves a 16 by 16 cell of an area's window (or its rays for another's).
        if (window_bits) {
            std::size_t leaves = 0;
            for (std::size_t i = r.begin() + 1; i < r.end(); ++i) leaves += (items[i] ^ items[i - 1]) >> 40 != 0;
            all_breaks += leaves;
        }
        if (!valid) all_valid = false;
    });
    if (!all_valid) validate_rays(rays);  // throws, naming the first bad ray
    breaks = window_bits ? all_breaks.load() : n;  // keys of areas alone say nothing of the order
    return window_bits;
}

template <Mode mode>
void Scene::trace_coherent(std::span<const Ray> rays, const HitSink& hits) const {
    const std::size_t n = rays.size();
    // The batch's temporaries come from the scratch cache (scratch.h): freshly mapped, their
    // pages' faults cost a tenth of a batch's time.
    detail::ScratchArray<std::uint64_t> items(n);
    detail::ScratchArray<Part> parts(n);
    std::size_t breaks = 0;
    const int shift = classify(rays, items.data(), parts.data(), breaks);
    // One ray, classified: its local part through its area's local BVH, or the global BVH.
    const auto answer = [&](const Ray& ray, const Part& part, std::size_t a) -> Hit {
        NoStats none;
        if (a >= areas_.size() || !locals_[a]) return global_->intersect<mode>(ray, none);  // no area, or no triangle
        SceneRayStats unused;
        if (std::isnan(part.a)) return trace<mode, NoStats>(ray, unused);  // a part before, the paper's protocol
        if (part.a <= part.b) {
            Ray local = ray;
            local.tmin = part.a;
            local.tmax = part.b;
            const Hit hit = part.space.dz > 0 ? spaces_[a]->intersect<mode>(local, part.space, none)
                                              : locals_[a]->intersect<mode>(local, none);
            if (hit.found() || complete_[a]) return hit;  // a complete local BVH traced the whole segment
        }
        return after_local<mode, NoStats>(ray, a, {double(ray.tmin), part.a, part.b, false}, unused);
    };
    const auto area_of = [&](std::uint64_t item) { return std::size_t(item >> (32 + shift)); };
    constexpr std::size_t kBlock = 1024;
    const std::size_t blocks = (n + kBlock - 1) / kBlock;
    if (!sort_rays_) {  // trees that fit in cache: the caller's order, with no sort
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const auto& r) {
            for (std::size_t i = r.begin() * kBlock, end = std::min(n, r.end() * kBlock); i < end; ++i)
                hits(i, answer(rays[i], parts[i], area_of(items[i])));
        });
        return;
    }
    // Blocks of an order, the j-th ray of which is ray(j) with part(j), number index(j) in the
    // caller's. The local parts of a plane area's rays go through its local BVH in runs
    // (TriangleBvh::intersect_run: rays of one direction as packets), and what a local part
    // leaves after a miss as in `answer`; other rays one by one. Each answer goes straight to its
    // place in the caller's order.
    const auto trace_blocks = [&](const auto& ray, const auto& part, const auto& index) {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const auto& r) {
            constexpr int kRun = 64;
            Ray run[kRun];
            Hit found[kRun];
            std::size_t at[kRun];
            std::size_t run_area = 0;
            int m = 0;
            const auto flush = [&] {
                locals_[run_area]->intersect_run<mode>(std::span<const Ray>(run, std::size_t(m)), found);
                for (int q = 0; q < m; ++q) {
                    const std::size_t j = at[q];
                    if (found[q].found() || complete_[run_area]) {
                        hits(index(j), found[q]);
                        continue;
                    }
                    SceneRayStats unused;
                    const Plan plan{double(ray(j).tmin), part(j).a, part(j).b, false};
                    hits(index(j), after_local<mode, NoStats>(ray(j), run_area, plan, unused));
                }
                m = 0;
            };
            for (std::size_t j = r.begin() * kBlock, end = std::min(n, r.end() * kBlock); j < end; ++j) {
                const std::size_t a = area_of(items[j]);
                const Part& p = part(j);
                // Runs only of a plane area's rays: only rays of one direction make packets.
                // (A ray-space tree takes single rays: a box test there costs a packet's.)
                if (a >= areas_.size() || !locals_[a] || !typed_[a].plane || spaces_[a] || !(p.a <= p.b)) {
                    hits(index(j), answer(ray(j), p, a));
                    continue;
                }
                if (m == kRun || (m > 0 && a != run_area)) flush();
                run_area = a;
                run[m] = ray(j);
                run[m].tmin = p.a;
                run[m].tmax = p.b;
                at[m++] = j;
            }
            if (m > 0) flush();
        });
    };
    // A caller's order that stays in one cell of a 16 by 16 grid of an area's window for
    // kInOrderRun rays at a time, on average, is coherent already (a camera's or a light's rays
    // in scanline order): the sort and the gather would cost more than they save.
    constexpr std::size_t kInOrderRun = 4;
    if (breaks * kInOrderRun <= n) {
        trace_blocks([&](std::size_t j) -> const Ray& { return rays[j]; },
                     [&](std::size_t j) -> const Part& { return parts[j]; }, [](std::size_t j) { return j; });
        return;
    }
    radix_sort(std::span<std::uint64_t>(items.data(), n), std::bit_width(areas_.size()) + shift);
    // The rays and their parts in that order, side by side (one pass of scattered reads, many in
    // flight at once, rather than a cache miss at each ray as it is traced).
    struct Sorted {
        Ray ray;
        Part part;
    };
    detail::ScratchArray<Sorted> sorted(n);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 4096), [&](const auto& r) {
        for (std::size_t j = r.begin(); j < r.end(); ++j) {
            const auto i = std::uint32_t(items[j]);
            sorted[j] = {rays[i], parts[i]};
        }
    });
    trace_blocks([&](std::size_t j) -> const Ray& { return sorted[j].ray; },
                 [&](std::size_t j) -> const Part& { return sorted[j].part; },
                 [&](std::size_t j) { return std::uint32_t(items[j]); });
}

void Scene::trace(std::span<const Ray> rays, Mode mode, HitSink hits, std::span<SceneRayStats> stats,
                  std::span<TraversalStats> global_stats, int threads, RayOrder order) const {
    if (hits.size() != rays.size() || (!stats.empty() && stats.size() != rays.size()) ||
        (!global_stats.empty() && global_stats.size() != rays.size()))
        throw std::invalid_argument("Scene::trace: output arrays must be as long as the ray batch");
    if (areas_.empty() && stats.empty() && global_stats.empty()) {  // no area: the global BVH's batch
        // In the caller's order, as a coherent batch keeps the rays of no area.
        global_->intersect(rays, mode, hits, {}, {}, threads, RayOrder::caller);
        return;
    }
    if (order == RayOrder::coherent && stats.empty() && global_stats.empty() && mode != Mode::all) {
        detail::run_with_threads(threads, [&] {
            if (mode == Mode::closest) trace_coherent<Mode::closest>(rays, hits);
            else trace_coherent<Mode::any>(rays, hits);
        });
        return;  // the rays were validated as they were ordered
    }
    validate_rays(rays);
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 256), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                SceneRayStats* s = stats.empty() ? nullptr : &stats[i];
                TraversalStats* g = global_stats.empty() ? nullptr : &(global_stats[i] = {});
                switch (mode) {
                    case Mode::closest:
                        hits(i, trace<Mode::closest>(rays[i], s));
                        if (g) (void)global_->intersect<Mode::closest>(rays[i], *g);
                        break;
                    case Mode::any:
                        hits(i, trace<Mode::any>(rays[i], s));
                        if (g) (void)global_->intersect<Mode::any>(rays[i], *g);
                        break;
                    case Mode::all:
                        hits(i, trace<Mode::all>(rays[i], s));
                        if (g) (void)global_->intersect<Mode::all>(rays[i], *g);
                        break;
                }
            }
        });
    });
}

}  // namespace bvhlab
