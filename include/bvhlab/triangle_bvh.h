// A BVH over a triangle mesh: the tree plus the triangles in leaf order, and the queries.
#pragma once

#include <algorithm>
#include <bit>
#include <cstdint>
#include <new>
#include <optional>
#include <span>
#include <type_traits>
#include <vector>

#include "bvhlab/archive.h"
#include "bvhlab/build.h"
#include "bvhlab/bvh.h"
#include "bvhlab/mesh.h"
#include "bvhlab/ray_order.h"
#include "bvhlab/stats.h"
#include "bvhlab/traverse.h"
#include "bvhlab/triangle_packet.h"
#include "bvhlab/wide_bvh.h"
#include "bvhlab/wide_traverse.h"

namespace bvhlab {

class RaySpace;
struct SpaceRay;

// Wall-clock seconds of the phases of a TriangleBvh's construction.
struct BuildTimings {
    double prepare = 0;  // validation, triangle boxes, degenerate triangles set aside
    double tree = 0;     // the builder: binning, splitting, partitioning, layout
    double reorder = 0;  // triangles copied into leaf order
    double collapse = 0; // the wide tree made from the binary one (width 4 and 8)
};

// A pass over the binary tree once its triangles are in leaf order (by primitive slot), before
// a wide tree is collapsed from it: it may swap the two children of a node (their Node records
// at first and first + 1), nothing else (order_for_any_hits, query_build.h).
using TreeRefiner = std::function<void(Bvh& tree, std::span<const Triangle> triangles)>;

class TriangleBvh {
public:
    // Validates the mesh (see Mesh::validate) and builds over its non-degenerate triangles, or
    // over those of `subset` (face indices) when one is given: an empty subset gives an empty
    // tree, which every ray misses. PAH and SPFH need `area`.
    // With params.width 4 or 8 the binary tree is collapsed into a wide one under the
    // probability that built it, and the queries trace the wide tree.
    // Heuristic::custom takes its probability from `custom` (build.h); `refine` is run on the
    // binary tree before the wide one is made.
    explicit TriangleBvh(const Mesh& mesh, const BuildParams& params = {}, int threads = 0,
                         const InfluenceArea* area = nullptr, BuildObserver* observer = nullptr,
                         std::optional<std::span<const std::uint32_t>> subset = std::nullopt,
                         const BoxProbabilityFunction* custom = nullptr, const TreeRefiner* refine = nullptr);

    // The binary tree, as built (whatever the width).
    [[nodiscard]] const Bvh& bvh() const { return bvh_; }
    [[nodiscard]] int width() const { return width_; }
    // The wide trees: their leaves point at triangle packets (first packet, triangle count),
    // not at primitive slots as collapse() gives them.
    [[nodiscard]] const WideBvh<4>& wide4() const { return wide4_; }
    [[nodiscard]] const WideBvh<8>& wide8() const { return wide8_; }
    [[nodiscard]] const BuildTimings& timings() const { return timings_; }
    [[nodiscard]] std::size_t triangle_count() const { return triangle_count_; }
    // Leaf slots: the triangle count, plus the references spatial splits duplicated.
    [[nodiscard]] std::size_t reference_count() const { return bvh_.prim_ids.size(); }
    [[nodiscard]] std::size_t memory_bytes() const {
        return bvh_.memory_bytes() + wide4_.memory_bytes() + wide8_.memory_bytes() +
               tris_.size() * sizeof(Triangle) + packets_.size() * sizeof(TrianglePacket);
    }
    // The triangles the tree holds, each once (spatial splits reference some from several
    // leaves), with their faces, in the order their first leaf slots come.
    void held_triangles(std::vector<Triangle>& triangles, std::vector<std::uint32_t>& faces) const;
    // Nodes and leaves of the tree that is traced (the wide one for width 4 and 8).
    [[nodiscard]] std::size_t traced_node_count() const;
    [[nodiscard]] std::size_t traced_leaf_count() const;
    // The cost model (Bvh::predicted_cost, WideBvh::predicted_cost) of the tree that is traced.
    [[nodiscard]] double predicted_cost(const CostConstants& costs,
                                        const std::function<double(const Aabb&)>& probability) const;
    [[nodiscard]] double sah_cost(const CostConstants& costs = {}) const;

    // One ray. Ties in t go to the smaller triangle index, so the answer does not depend on the
    // tree. In `all` mode the hit is the nearest one and *hit_count counts every hit (in the other
    // modes it is 1 on a hit, 0 on a miss).
    template <Mode mode, class Stats = NoStats>
    [[nodiscard]] Hit intersect(const Ray& ray, Stats& stats, std::uint32_t* hit_count = nullptr) const {
        switch (width_) {
            case 4: return intersect<mode>(wide4_, ray, stats, hit_count);
            case 8: return intersect<mode>(wide8_, ray, stats, hit_count);
            default: return intersect<mode>(bvh_, ray, stats, hit_count);
        }
    }

    // A batch, in parallel (threads <= 0: all cores), its answers written to `hits` (records or
    // one array a field). A bad ray throws RayError naming it (validate_rays): each ray is checked
    // as it is traced, and the batch is refused after the pass that found one. `stats` and
    // `hit_counts` are filled when not empty; each must then be as long as `rays`. With
    // RayOrder::coherent, closest and any queries without counters are traced in a Morton
    // order (ray_order.h); the answers are the same, in the caller's order.
    void intersect(std::span<const Ray> rays, Mode mode, HitSink hits, std::span<TraversalStats> stats = {},
                   std::span<std::uint32_t> hit_counts = {}, int threads = 0,
                   RayOrder order = RayOrder::caller) const;

    // Rays that travel together (a coherent order's neighbours), closest or any hit, their
    // answers to hits[i]: each packet_end run of at least kPacketMinLanes rays goes through
    // intersect_packet, the others (and every ray of a binary tree) ray by ray. The answers are
    // intersect<mode>'s ray by ray (any mode: a hit wherever it finds one). src/packet_trace.cpp.
    template <Mode mode>
    void intersect_run(std::span<const Ray> rays, Hit* hits) const;
    // Up to RayPacket::kLanes rays of one direction (ray_packet.h: RayPacket::joins) through the
    // wide tree as one packet, one SIMD lane a ray, continuing as single rays where fewer than
    // kPacketMinLanes of them are left in a subtree; any other rays (and a binary tree's) one
    // by one.
    template <Mode mode>
    void intersect_packet(std::span<const Ray> rays, Hit* hits) const;
    // Where the packet that starts at rays[i] ends: the rays after it that join it (one
    // direction, tmin >= 0) while all their origins lie within `spread` of each other on every
    // axis, at most RayPacket::kLanes in all; i + 1 when spread is 0. packet_spread() is
    // kPacketSpread of the tree's largest extent (0 for a binary tree): rays of one direction
    // spread over the scene part at the root, and cost more as a packet than alone.
    [[nodiscard]] std::size_t packet_end(std::span<const Ray> rays, std::size_t i, float spread) const;
    [[nodiscard]] float packet_spread() const;
    static constexpr int kPacketMinLanes = 2;
    static constexpr float kPacketSpread = 1.0f / 32;

    // The tree as a file (ArchiveKind::triangle_bvh; src/save.cpp), and a tree read back from
    // one: it answers every query as the saved tree did. The build parameters are not kept.
    // load checks the file (ArchiveReader) and the tree's structure, and throws ArchiveError.
    [[nodiscard]] std::string save() const;
    [[nodiscard]] static TriangleBvh load(std::string_view file, const std::string& source = "bytes");
    // The same, as one part of a larger file.
    void save(ArchiveWriter& out) const;
    [[nodiscard]] static TriangleBvh load(ArchiveReader& in);

private:
    friend class SpaceBvh;
    TriangleBvh() = default;  // for load
    // With `space`, the boxes are the triangles' in that ray space (RaySpace::bounds): such a
    // tree answers only own rays, through intersect_in_space (SpaceBvh).
    TriangleBvh(const Mesh& mesh, const BuildParams& params, int threads, const InfluenceArea* area,
                BuildObserver* observer, std::optional<std::span<const std::uint32_t>> subset,
                const BoxProbabilityFunction* custom, const TreeRefiner* refine, const RaySpace* space);
    // An own ray through the 8-wide tree of a ray-space build (defined in ray_space.h).
    template <Mode mode, class Stats>
    [[nodiscard]] Hit intersect_in_space(const Ray& ray, const SpaceRay& space, Stats& stats) const;
    // Throws through `in` unless every index of the loaded tree stays inside its arrays.
    void check_structure(const ArchiveReader& in) const;

    // Of an all-hits query: the faces several leaves reference (`shared`, sorted) that it has
    // counted, so that each is counted once.
    struct SharedHits {
        const std::vector<std::int32_t>* shared = nullptr;
        std::vector<std::int32_t> counted;
        // 1 unless `prim` is shared and already counted.
        std::uint32_t first(std::int32_t prim) {
            if (shared->empty() || !std::binary_search(shared->begin(), shared->end(), prim)) return 1;
            if (std::find(counted.begin(), counted.end(), prim) != counted.end()) return 0;
            counted.push_back(prim);
            return 1;
        }
    };
    struct NoSharedHits {};

    // What a query keeps of its hits: the nearest (ties to the smaller index), or the first.
    template <Mode mode>
    struct Record {
        Hit hit;
        std::uint32_t hits = 0;
        [[no_unique_address]] std::conditional_t<mode == Mode::all, SharedHits, NoSharedHits> shared;
        // A hit of face `prim`; true when the traversal may stop.
        bool operator()(float t, float u, float v, std::int32_t prim, float& tmax) {
            if constexpr (mode == Mode::any) {
                hit = {t, prim, u, v};
                return true;
            }
            if constexpr (mode == Mode::all) hits += shared.first(prim);
            if (t < hit.t || (t == hit.t && prim < hit.prim)) {
                hit = {t, prim, u, v};
                if constexpr (mode == Mode::closest) tmax = t;
            }
            return false;
        }
    };
    // A T made in place on demand: std::optional cleared a LeafRay's 272 bytes for every ray.
    // T must be trivially destructible (nothing is destroyed).
    template <class T>
    class Deferred {
    public:
        static_assert(std::is_trivially_destructible_v<T>);
        explicit operator bool() const { return made_ != nullptr; }
        void emplace(const Ray& ray) { made_ = ::new (static_cast<void*>(storage_)) T(ray); }
        const T& operator*() const { return *made_; }
        const T* operator->() const { return made_; }

    private:
        alignas(T) unsigned char storage_[sizeof(T)];
        const T* made_ = nullptr;
    };

    // A ray set up for triangles, made at its first leaf: most rays of a wide camera never reach one.
    struct LeafRay {
        TriangleRay scalar;
        PacketRay packet;
        explicit LeafRay(const Ray& r) : scalar(r), packet(scalar) {}
    };

    // A wide tree's leaf (packets [first, ...), count triangles) against one ray. Inlined into
    // the traversal's leaf callback (a call of its own cost 3% more instructions a ray).
    template <Mode mode, class Stats>
    [[gnu::always_inline]] bool wide_leaf(const LeafRay& ray, float tmin, std::uint32_t first, std::uint32_t count,
                                          float& tmax, Stats& stats, Record<mode>& record) const {
        stats.triangles(count);
        const std::uint32_t end = first + (count + TrianglePacket::kLanes - 1) / TrianglePacket::kLanes;
        for (std::uint32_t k = first; k < end; ++k) {
            const TrianglePacket& p = packets_[k];
            const PacketRay::Result r = ray.packet.intersect(p, ray.scalar, tmin, tmax);
            for (unsigned lanes = r.hits; lanes != 0; lanes &= lanes - 1) {
                const int lane = std::countr_zero(lanes);
                // A hit of an earlier lane may have shortened the segment.
                if (mode == Mode::closest && r.t[lane] > tmax) continue;
                if (record(r.t[lane], r.u[lane], r.v[lane], p.prim[lane], tmax)) return true;
            }
            for (unsigned lanes = r.scalar; lanes != 0; lanes &= lanes - 1) {
                const int lane = std::countr_zero(lanes);
                float t, u, v;
                if (!ray.scalar.intersect(p.triangle(lane), tmin, tmax, t, u, v)) continue;
                if (record(t, u, v, p.prim[lane], tmax)) return true;
            }
        }
        return false;
    }

    template <Mode mode, class Tree, class Stats>
    [[nodiscard]] Hit intersect(const Tree& tree, const Ray& ray, Stats& stats, std::uint32_t* hit_count) const {
        Record<mode> record;
        if constexpr (mode == Mode::all) record.shared.shared = &shared_;
        // A binary tree's leaves hold single triangles: no packet test to set up.
        Deferred<std::conditional_t<std::is_same_v<Tree, Bvh>, TriangleRay, LeafRay>> shear;
        traverse<mode>(tree, ray, stats, [&](std::uint32_t first, std::uint32_t count, float& tmax) {
            if (!shear) shear.emplace(ray);
            if constexpr (std::is_same_v<Tree, Bvh>) {
                for (std::uint32_t i = first, end = first + count; i < end; ++i) {
                    stats.triangle();
                    float t, u, v;
                    if (!shear->intersect(tris_[i], ray.tmin, tmax, t, u, v)) continue;
                    if (record(t, u, v, std::int32_t(bvh_.prim_ids[i]), tmax)) return true;
                }
                return false;
            } else {
                return wide_leaf<mode>(*shear, ray.tmin, first, count, tmax, stats, record);
            }
        }, [&](std::uint32_t first, std::uint32_t) {
            // A wide leaf's first packet (asking for all of them measured slower: many leaves
            // met are culled before they are visited).
            if constexpr (!std::is_same_v<Tree, Bvh>) __builtin_prefetch(packets_.data() + first);
        });
        if (hit_count) *hit_count = mode == Mode::all ? record.hits : std::uint32_t(record.hit.found());
        return record.hit;
    }

    // A packet of rays[0, count) (one shape) through a wide tree, and the walk of one of its
    // rays from a subtree on, as intersect does it (src/packet_trace.cpp).
    template <Mode mode, int N>
    void trace_packet(const WideBvh<N>& tree, const Ray* rays, int count, Hit* hits) const;
    template <Mode mode, int N>
    void walk_from(const WideBvh<N>& tree, const Ray& ray, TraversalEntry from, Record<mode>& record) const;

    template <int N>
    void pack_leaves(WideBvh<N>& wide, std::span<const Triangle> triangles);
    // shared_ from the leaves' references.
    void mark_shared();
    // Hits of triangle i name face faces[i] (a tree built over a mesh of its own, SpaceBvh).
    void renumber_faces(std::span<const std::uint32_t> faces);

    Bvh bvh_;
    int width_ = 2;
    WideBvh<4> wide4_;  // for width 4
    WideBvh<8> wide8_;  // for width 8
    std::vector<Triangle> tris_;  // for width 2: tris_[i] is face bvh_.prim_ids[i]
    // For width 4 and 8: the wide tree's leaves point here (first packet; count triangles).
    std::vector<TrianglePacket, AlignedAllocator<TrianglePacket, 64>> packets_;
    std::size_t triangle_count_ = 0;
    // The faces more than one leaf slot references (spatial splits), in increasing order.
    std::vector<std::int32_t> shared_;
    BuildTimings timings_;
};

}  // namespace bvhlab
