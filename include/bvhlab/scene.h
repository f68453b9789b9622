// The specialised scene: one local BVH per influence area over exactly
// the triangles its volume meets, one global BVH over all, a top-level index over the volumes,
// and the exact rule that makes specialisation never change an answer.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "bvhlab/archive.h"
#include "bvhlab/area.h"
#include "bvhlab/build.h"
#include "bvhlab/mesh.h"
#include "bvhlab/paper.h"
#include "bvhlab/query_build.h"
#include "bvhlab/ray_space.h"
#include "bvhlab/stats.h"
#include "bvhlab/toplevel.h"
#include "bvhlab/triangle_bvh.h"

namespace bvhlab {

enum class RaySpaceTrees { off, where_cheaper, always };

struct SceneParams {
    BuildParams local;   // heuristic pah (every orientation) by default
    BuildParams global;  // heuristic sah
    IndexKind index = IndexKind::octree;
    IndexParams index_params;
    double affinity_deg = 5.0;  // a ray is affine within this angle of its area's direction
    // The paper's protocol: affinity |cos| > 0.99 (opposite directions too), any local hit
    // final, the whole segment traced again globally on a local miss. Not exact.
    bool compat_paper = false;
    // The original program's octree (paper.h) of index_params.max_depth levels decides which
    // triangles each local BVH holds (a vertex in a cell that lists the area) and which areas a
    // ray's origin is in (its cell's list). Not exact.
    bool paper_octree = false;
    // A coherent batch is sorted only when the trees outgrow this many bytes, or when a plane
    // area's rays can go as packets: below that they stay in cache in any order, and the sort,
    // the gather and the answers' scattered writes cost more than they save (0: always sorted).
    // Not saved with the scene.
    std::size_t sort_above_bytes = std::size_t(1) << 20;
    // Each plane or point area's local triangles are also built into a tree in the area's ray
    // space, and a point area's into a grid over its window too (ray_space.h); the cheaper is
    // kept where it costs less than the local tree on a grid of the area's rays (or always, or
    // never): a coherent batch traces the area's own rays through it, with the same answers.
    // Not saved with the scene: load makes them again, as it is told.
    RaySpaceTrees ray_space = RaySpaceTrees::where_cheaper;
    // The local trees' query: all builds them on local.heuristic's P (PAH: the all-hits cost);
    // closest and any build each for that query from its area's visibility through the global
    // BVH on a raster of visibility_resolution squared cells, the candidate on P_reach, on the
    // area's P or on SA that the visibility predicts cheapest kept (build_for_query,
    // query_build.h; docs/visibility.md). Needs local.heuristic pah.
    Mode local_query = Mode::all;
    int visibility_resolution = 256;

    SceneParams() { local.heuristic = Heuristic::pah; }
};

// What one ray cost, and how it was answered.
struct SceneRayStats {
    std::int32_t area = -1;         // the affine area whose local BVH was used, or -1
    bool resolved_locally = false;  // settled without the global BVH (a final miss included)
    TraversalStats local;           // in the local BVH (plus the test of the rest against the scene bounds)
    TraversalStats fallback;        // in the global BVH
    LookupStats lookup;
};

class Scene {
public:
    // How near a volume a ray's origin counts as in it, relative to the scene's scale (its
    // diagonal plus its largest coordinate): rounding of origins sampled on a boundary.
    static constexpr double kTolerance = 4e-7;

    // `areas` must outlive the scene. Throws AreaError for an area whose volume
    // misses the mesh's bounds. An area whose volume meets no triangle gets no local BVH.
    // `local_observers`, when given, has one entry (or nullptr) per area and watches the build
    // of that area's local BVH.
    Scene(const Mesh& mesh, std::span<const InfluenceArea* const> areas, const SceneParams& params = {},
          int threads = 0, std::span<BuildObserver* const> local_observers = {});

    template <Mode mode>
    [[nodiscard]] Hit trace(const Ray& ray, SceneRayStats* stats = nullptr) const;

    // A batch in parallel. In mode `all` the answer is still the nearest hit, and the counters
    // are those of traversals that never stop early (the cost model's, and the paper's "real
    // cost"). `stats` and `global_stats` (the global BVH alone on each ray) are filled when
    // not empty.
    // Without counters, closest and any queries are traced in coherent order (RayOrder::coherent,
    // the default): grouped by affine area, each group along a Morton curve of its window (where
    // the trees outgrow SceneParams::sort_above_bytes), each ray's local part through its area's
    // local BVH.
    void trace(std::span<const Ray> rays, Mode mode, HitSink hits, std::span<SceneRayStats> stats = {},
               std::span<TraversalStats> global_stats = {}, int threads = 0,
               RayOrder order = RayOrder::coherent) const;

    // The first area (in order) the ray is affine to: origin in the volume, direction within
    // the tolerance of the area's direction there; or, for a point area, origin at the eye
    // (within the tolerance) and direction inside the frustum (a shadow ray from its light).
    // -1 if none.
    [[nodiscard]] std::int32_t affine_area(const Ray& ray, LookupStats& lookup) const;

    [[nodiscard]] const TriangleBvh& global() const { return *global_; }
    // The local BVH of an area, or nullptr when its volume meets no triangle.
    [[nodiscard]] const TriangleBvh* local(std::size_t area) const { return locals_[area].get(); }
    // The ray-space tree or grid of an area, or nullptr when it has none (SceneParams::ray_space).
    [[nodiscard]] const SpaceBvh* space_tree(std::size_t area) const { return spaces_[area].get(); }
    // Of a local tree built for a query (SceneParams::local_query): the candidate kept and what
    // each was predicted to cost; nullptr for any other, and for every tree of a loaded scene.
    [[nodiscard]] const QueryChoice* local_query_build(std::size_t area) const {
        return area < local_choices_.size() && local_choices_[area] ? &*local_choices_[area] : nullptr;
    }
    [[nodiscard]] const TopLevelIndex& index() const { return *index_; }
    [[nodiscard]] std::size_t area_count() const { return areas_.size(); }

    // The scene as a file (ArchiveKind::scene; src/save.cpp): its trees, its parameters and a
    // fingerprint of each area (its volume's planes). load takes the same areas as the
    // constructor did (which must outlive the scene) and refuses others by number; the index
    // over the volumes is made again. The build parameters are not kept. Throws ArchiveError.
    [[nodiscard]] std::string save() const;
    // `ray_space` says which ray-space structures the loaded scene makes (SceneParams::ray_space).
    [[nodiscard]] static std::unique_ptr<Scene> load(std::string_view file, std::span<const InfluenceArea* const> areas,
                                                     const std::string& source = "bytes",
                                                     RaySpaceTrees ray_space = RaySpaceTrees::where_cheaper);
    void save(ArchiveWriter& out) const;
    [[nodiscard]] static std::unique_ptr<Scene> load(ArchiveReader& in, std::span<const InfluenceArea* const> areas,
                                                     RaySpaceTrees ray_space = RaySpaceTrees::where_cheaper);

private:
    Scene() = default;  // for load
    // Batches without counters find the affine area of each ray by testing every volume when
    // the scene has at most this many areas, and through the index otherwise.
    static constexpr std::size_t kDirectAreas = 4;
    // Whether the ray's direction lies within the affinity of the area's direction where it
    // starts: alignment >= cos_tolerance |dir| (the paper's |alignment| > 0.99 |dir|), decided on
    // squares, with no square root or division (which made up a third of a batch's first pass).
    // The verdict only chooses which tree traces a ray; every answer is exact either way.
    [[nodiscard, gnu::always_inline]] bool affine_to(const Ray& ray, std::uint32_t area) const {
        const Typed& t = typed_[area];
        const DVec3 d = d3(ray.dir);
        // alignment = c / sqrt(w2): a point area's is (org - eye) . dir / |org - eye|.
        double c, w2 = 1;
        if (t.plane) {
            c = t.plane->alignment(ray);
        } else if (t.point) {
            const DVec3 w = d3(ray.org) - t.point->frame().origin;
            w2 = dot(w, w);
            c = w2 > 0 ? dot(w, d) : dot(t.point->frame().forward, d);
            if (!(w2 > 0)) w2 = 1;
        } else {
            c = areas_[area]->alignment(ray);
        }
        const double bound = w2 * dot(d, d);  // c^2 against k^2 |org - eye|^2 |dir|^2
        if (params_.compat_paper) return c * c > 0.99 * 0.99 * bound;
        const double k = cos_tolerance_;
        return k >= 0 ? c >= 0 && c * c >= k * k * bound : c >= 0 || c * c <= k * k * bound;
    }
    // An origin's gaps to an area's planes, offset - n . org (PlaneLanes' halves), as the
    // volume test finds them, for the plan; `area` -1 when none were kept.
    struct Gaps {
        std::int32_t area = -1;
        PlaneLanes::D half[2] = {};
    };
    // affine_area's answer, by testing every volume, except that a ray from a point area's eye
    // goes to that area even where an earlier area's volume takes it too (any area a ray is
    // affine to answers it exactly, and its eye's serves it best); with `gaps`, also those of the
    // area found. Inlined (as plan is) into the batch's first pass: the calls' frames cost as much
    // as a volume test.
    [[nodiscard, gnu::always_inline]] std::int32_t affine_area_directly(const Ray& ray, Gaps* gaps = nullptr) const;
    // The first point area before `found` (an area the ray is affine to, or -1: any) whose eye
    // the ray starts at, its direction inside the frustum; `found` if none.
    [[nodiscard]] std::int32_t eye_area_before(const Ray& ray, std::int32_t found) const;
    // typed_ and eyes_ from areas_ (and the affinity: cos_tolerance_, compat_paper).
    void type_areas();
    // complete_ and sort_rays_ from the trees.
    void survey_trees();
    // spaces_: each plane or point area's ray-space tree or grid, where kept (SceneParams::ray_space),
    // and whole_own_.
    void make_space_trees(int threads);
    // How an affine ray's segment is split: [a, b] in the local BVH (nothing when a > b) and,
    // when `before`, first the part up to `in` in the global BVH.
    struct Plan {
        double in;
        float a, b;
        bool before;
    };
    // The plan of a ray affine to `area`: its six planes at once (PlaneLanes), from the
    // origin's gaps when they are the area's.
    [[nodiscard, gnu::always_inline]] Plan plan(const Ray& ray, std::size_t area, const Gaps* gaps = nullptr) const;
    template <Mode mode, class Counter>
    [[nodiscard]] Hit trace(const Ray& ray, SceneRayStats& stats) const;
    // [t0, t1] of the ray in `bvh` (none: a miss), counted into `into`.
    template <Mode mode, class Counter>
    [[nodiscard]] Hit piece(const TriangleBvh* bvh, const Ray& ray, float t0, float t1, TraversalStats& into) const;
    // The rest of a ray affine to `area` after its local part found nothing.
    template <Mode mode, class Counter>
    [[nodiscard]] Hit after_local(const Ray& ray, std::size_t area, const Plan& plan, SceneRayStats& stats) const;
    // A ray's local part [a, b] in a coherent batch (Plan, without the part before the volume),
    // or a = NaN for a ray of an area with a local BVH that takes the ray by ray path (a part
    // before the volume, the paper's protocol); and an own ray's place in the area's ray space.
    // A ray of no area, or of an area without a local BVH, goes to the global BVH whole.
    struct Part {
        float a, b;
        SpaceRay space;  // where the area's ray-space structure takes the ray (dz > 0), else dz = 0
    };
    // The first pass over a batch: each ray checked, and its key and local part, in the caller's
    // order: items[i] = key << 32 | i, parts[i]. The key groups rays by affine area, each group
    // along a Morton curve of where its rays cross the area's window: key >> (the returned shift)
    // is the ray's affine area (area_count() for none). `breaks`: how many rays of a sorted
    // batch's key lie in another 16 by 16 cell of the window than the ray before (in the
    // caller's order), a measure of how coherent that order is already.
    [[nodiscard]] int classify(std::span<const Ray> rays, std::uint64_t* items, Part* parts, std::size_t& breaks) const;
    // A batch in coherent order, ray by ray from the first pass (closest and any modes, no counters).
    template <Mode mode>
    void trace_coherent(std::span<const Ray> rays, const HitSink& hits) const;

    std::vector<const InfluenceArea*> areas_;
    // Each area as its own class where it is one of the two (else nullptr), so that the
    // per-ray rule (affine_to, window_point) reads it directly, inlined.
    struct Typed {
        const PlaneArea* plane = nullptr;
        const PointArea* point = nullptr;
        // A plane area's direction, and whether a ray of exactly that direction is affine to it
        // (affine_to, made once: a plane area's alignment does not depend on the origin).
        Vec3 direction{};
        bool own_direction_affine = false;
    };
    std::vector<Typed> typed_;
    [[nodiscard]] Point2 window_point(const Ray& ray, std::size_t area) const {
        const Typed& t = typed_[area];
        return t.plane   ? t.plane->window_point(ray)
               : t.point ? t.point->window_point(ray)
                         : areas_[area]->window_point(ray);
    }
    std::vector<std::unique_ptr<TriangleBvh>> locals_;
    // Per area: its ray-space tree or grid where one is kept (SceneParams::ray_space), else nullptr.
    std::vector<std::unique_ptr<SpaceBvh>> spaces_;
    // The areas with a complete local tree and a ray-space structure, or a plane area's own
    // direction, in order: their own rays are traced whole, there or by packets (classify).
    std::vector<std::uint32_t> whole_own_;
    std::vector<std::optional<QueryChoice>> local_choices_;  // as locals_, while built
    std::unique_ptr<TriangleBvh> global_;
    std::unique_ptr<TopLevelIndex> index_;
    std::unique_ptr<PaperOctree> paper_octree_;  // with params.paper_octree
    SceneParams params_;
    // Per area: every triangle of the mesh lies in its closed volume. A ray leaves a convex
    // volume once, so what is left of it past the volume can hit nothing.
    std::vector<char> holds_all_;
    // Per area: its local BVH holds every triangle the global BVH holds, so it answers any
    // segment alone (the plan is then the whole segment).
    std::vector<char> complete_;
    bool sort_rays_ = true;  // whether a coherent batch is sorted (SceneParams::sort_above_bytes)
    // The point areas, in order: a ray from one's eye is its ray. Their local BVHs also hold
    // every triangle between the eye and the near plane, so such a ray is traced locally from
    // its start.
    std::vector<std::uint32_t> eyes_;
    double cos_tolerance_ = 1;
    double scale_ = 1;      // the scene's diagonal plus its largest coordinate
    double tolerance_ = 0;  // how near a volume a ray's origin counts as in it

public:
    [[nodiscard]] double tolerance() const { return tolerance_; }
};

}  // namespace bvhlab
