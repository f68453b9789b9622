#include "bvhlab/triangle_bvh.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <stdexcept>

#include "bvhlab/clip.h"
#include "bvhlab/paper.h"
#include "bvhlab/ray_packet.h"
#include "bvhlab/ray_space.h"
#include "parallel.h"
#include "scratch.h"

namespace bvhlab {

TriangleBvh::TriangleBvh(const Mesh& mesh, const BuildParams& params, int threads, const InfluenceArea* area,
                         BuildObserver* observer, std::optional<std::span<const std::uint32_t>> selection,
                         const BoxProbabilityFunction* custom, const TreeRefiner* refine)
    : TriangleBvh(mesh, params, threads, area, observer, selection, custom, refine, nullptr) {}

TriangleBvh::TriangleBvh(const Mesh& mesh, const BuildParams& params, int threads, const InfluenceArea* area,
                         BuildObserver* observer, std::optional<std::span<const std::uint32_t>> selection,
                         const BoxProbabilityFunction* custom, const TreeRefiner* refine, const RaySpace* space) {
    if (space && (params.spatial_splits || params.paper_splits || params.width == 2))
        throw ParameterError("a ray-space tree is 4 or 8 wide and built with object splits");
    using Clock = std::chrono::steady_clock;
    const auto seconds_since = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };
    auto start = Clock::now();
    mesh.validate();
    const bool all = !selection.has_value();
    const std::span<const std::uint32_t> subset = all ? std::span<const std::uint32_t>{} : *selection;
    for (std::size_t i = 0; i < subset.size(); ++i)
        if (subset[i] >= mesh.faces.size())
            throw MeshError("triangle subset entry " + std::to_string(i) + " is " +
                                        std::to_string(subset[i]) + ", out of range for " +
                                        std::to_string(mesh.faces.size()) + " faces");
    const std::size_t m = all ? mesh.faces.size() : subset.size();
    auto face_of = [&](std::size_t i) { return all ? std::uint32_t(i) : subset[i]; };
    detail::ScratchArray<Aabb> box_store(m);
    std::vector<std::uint32_t> faces;  // the face of each box, unless it is the identity
    std::vector<char> degenerate(m);
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, m, 4096), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                const Triangle tri = mesh.triangle(face_of(i));
                degenerate[i] = tri.degenerate() && !params.paper_splits;  // the original kept them
                box_store[i] = space ? space->bounds(tri) : tri.bounds();
            }
        });
    });
    std::size_t kept_boxes = m;
    if (!all || std::find(degenerate.begin(), degenerate.end(), 1) != degenerate.end()) {
        std::size_t kept = 0;
        for (std::size_t i = 0; i < m; ++i) {
            if (degenerate[i]) continue;
            faces.push_back(face_of(i));
            box_store[kept++] = box_store[i];
        }
        kept_boxes = kept;
    }
    const std::span<const Aabb> boxes(box_store.data(), kept_boxes);
    timings_.prepare = seconds_since(start);
    start = Clock::now();
    // Spatial splits clip references to the triangles themselves.
    const ReferenceSplitter splitter = [&](std::uint32_t prim, const Aabb& box, int axis, float position, Aabb& left,
                                           Aabb& right) {
        split_triangle(mesh.triangle(faces.empty() ? face_of(prim) : faces[prim]), box, axis, position, left, right);
    };
    if (params.paper_splits) {  // the original's builder splits at the vertices' mean
        std::vector<Vec3> centres(boxes.size());
        for (std::size_t i = 0; i < boxes.size(); ++i) {
            const Triangle tri = mesh.triangle(faces.empty() ? face_of(i) : faces[i]);
            const Vec3 sum = tri.v0 + tri.v1 + tri.v2;
            centres[i] = {sum.x / 3.0f, sum.y / 3.0f, sum.z / 3.0f};
        }
        bvh_ = paper_build(boxes, centres, params, area, observer);
    } else {
        bvh_ = build(boxes, params, area, threads, observer, custom, params.spatial_splits ? &splitter : nullptr);
    }
    timings_.tree = seconds_since(start);
    start = Clock::now();
    // The triangles in leaf order: kept for width 2; for 4 and 8 packed into the leaves' packets
    // (pack_leaves) and dropped, so a scratch array.
    const std::size_t slots = bvh_.prim_ids.size();
    detail::ScratchArray<Triangle> to_pack(params.width > 2 ? slots : 0);
    if (params.width == 2) tris_.resize(slots);
    Triangle* const ordered = params.width > 2 ? to_pack.data() : tris_.data();
    detail::run_with_threads(threads, [&] {
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, slots, 4096), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                if (!faces.empty()) bvh_.prim_ids[i] = faces[bvh_.prim_ids[i]];
                ordered[i] = mesh.triangle(bvh_.prim_ids[i]);
            }
        });
    });
    const std::span<const Triangle> triangles(ordered, slots);
    timings_.reorder = seconds_since(start);
    triangle_count_ = boxes.size();
    mark_shared();
    if (refine && !bvh_.empty()) (*refine)(bvh_, triangles);
    start = Clock::now();
    width_ = params.width;
    if (width_ > 2 && !bvh_.empty()) {
        const auto probability = build_probability(params, area, bvh_.nodes[0].bounds(), custom);
        if (width_ == 4) {
            wide4_ = collapse<4>(bvh_, probability, params.costs, params.collapse, threads);
            detail::run_with_threads(threads, [&] { pack_leaves(wide4_, triangles); });
        } else {
            wide8_ = collapse<8>(bvh_, probability, params.costs, params.collapse, threads);
            detail::run_with_threads(threads, [&] { pack_leaves(wide8_, triangles); });
        }
    }
    timings_.collapse = seconds_since(start);
}

// Copies each leaf's triangles (`triangles`, by primitive slot) into packets of four, in leaf
// order, and points the leaf at its first packet. Each node's first packet is a prefix sum
// over the nodes before it, so the nodes are packed in parallel into the same array.
template <int N>
void TriangleBvh::pack_leaves(WideBvh<N>& wide, std::span<const Triangle> triangles) {
    constexpr int lanes = TrianglePacket::kLanes;
    const auto packets_of = [](const WideNode<N>& node) {
        std::size_t packets = 0;
        for (int c = 0, k = node.children(); c < k; ++c) packets += (node.count[c] + lanes - 1) / lanes;
        return packets;
    };
    const std::size_t nodes = wide.nodes.size();
    std::vector<std::uint32_t> start(nodes + 1);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nodes, 1024), [&](const auto& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) start[i + 1] = std::uint32_t(packets_of(wide.nodes[i]));
    });
    for (std::size_t i = 0; i < nodes; ++i) start[i + 1] += start[i];
    packets_.resize(start[nodes]);
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, nodes, 256), [&](const auto& r) {
        for (std::size_t n = r.begin(); n < r.end(); ++n) {
            WideNode<N>& node = wide.nodes[n];
            std::uint32_t next = start[n];
            for (int c = 0, k = node.children(); c < k; ++c) {
                if (node.count[c] == 0) continue;
                const std::uint32_t first = node.first[c], count = node.count[c];
                node.first[c] = next;
                for (std::uint32_t i = 0; i < count; i += lanes) {
                    TrianglePacket& p = packets_[next++];
                    for (int lane = 0; lane < lanes; ++lane) {
                        const bool used = i + std::uint32_t(lane) < count;
                        const Triangle& t = triangles[used ? first + i + std::uint32_t(lane) : first];
                        const Vec3 vertices[3] = {t.v0, t.v1, t.v2};
                        for (int v = 0; v < 3; ++v)
                            for (int a = 0; a < 3; ++a) p.v[v][a][lane] = used ? vertices[v][a] : 0.0f;
                        p.prim[lane] = used ? std::int32_t(bvh_.prim_ids[first + i + std::uint32_t(lane)]) : -1;
                    }
                }
            }
        }
    });
}

void TriangleBvh::held_triangles(std::vector<Triangle>& triangles, std::vector<std::uint32_t>& faces) const {
    triangles.clear();
    faces.clear();
    std::vector<char> seen;
    const auto add = [&](std::uint32_t face, const Triangle& tri) {
        if (face >= seen.size()) seen.resize(std::size_t(face) + 1, 0);
        if (seen[face]) return;
        seen[face] = 1;
        triangles.push_back(tri);
        faces.push_back(face);
    };
    if (width_ == 2) {
        for (std::size_t i = 0; i < tris_.size(); ++i) add(bvh_.prim_ids[i], tris_[i]);
        return;
    }
    for (const TrianglePacket& p : packets_)
        for (int lane = 0; lane < TrianglePacket::kLanes; ++lane)
            if (p.prim[lane] >= 0) add(std::uint32_t(p.prim[lane]), p.triangle(lane));
}

void TriangleBvh::renumber_faces(std::span<const std::uint32_t> faces) {
    for (std::uint32_t& id : bvh_.prim_ids) id = faces[id];
    for (TrianglePacket& packet : packets_)
        for (std::int32_t& prim : packet.prim)
            if (prim >= 0) prim = std::int32_t(faces[std::size_t(prim)]);
    mark_shared();
}

void TriangleBvh::mark_shared() {
    shared_.clear();
    if (bvh_.prim_ids.size() == triangle_count_) return;
    std::vector<std::uint32_t> ids = bvh_.prim_ids;
    std::sort(ids.begin(), ids.end());
    for (std::size_t i = 1; i < ids.size(); ++i)
        if (ids[i] == ids[i - 1] && (shared_.empty() || shared_.back() != std::int32_t(ids[i])))
            shared_.push_back(std::int32_t(ids[i]));
}

std::size_t TriangleBvh::traced_node_count() const {
    return width_ == 4 ? wide4_.node_count() : width_ == 8 ? wide8_.node_count() : bvh_.node_count();
}

std::size_t TriangleBvh::traced_leaf_count() const {
    return width_ == 4 ? wide4_.leaf_count() : width_ == 8 ? wide8_.leaf_count() : bvh_.leaf_count();
}

double TriangleBvh::predicted_cost(const CostConstants& costs,
                                   const std::function<double(const Aabb&)>& probability) const {
    switch (width_) {
        case 4: return wide4_.predicted_cost(costs, probability);
        case 8: return wide8_.predicted_cost(costs, probability);
        default: return bvh_.predicted_cost(costs, probability);
    }
}

double TriangleBvh::sah_cost(const CostConstants& costs) const {
    if (bvh_.empty()) return 0.0;
    const double root_area = std::max(double(bvh_.nodes[0].bounds().half_area()), 1e-300);
    return predicted_cost(costs, [&](const Aabb& b) { return double(b.half_area()) / root_area; });
}

namespace {

// The batch in the caller's order. Each ray is checked as it is traced (valid_ray, in the pass
// that reads it anyway); false if one was not, which validate_rays then names.
template <Mode mode>
bool trace_batch(const TriangleBvh& accel, std::span<const Ray> rays, const HitSink& hits,
                 std::span<TraversalStats> stats, std::span<std::uint32_t> counts) {
    std::atomic<bool> all_valid = true;
    const float spread = accel.packet_spread();
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 256), [&](const auto& r) {
        bool valid = true;
        for (std::size_t i = r.begin(); i < r.end(); ++i) {
            if (!valid_ray(rays[i])) {
                valid = false;
                continue;
            }
            if constexpr (mode != Mode::all) {
                // Neighbours of one direction close together (an orthographic camera's rows, a
                // plane wave) go as a packet.
                // (The next ray is looked at here first: most batches have no such neighbours.)
                const bool pair = spread > 0 && i + 1 < r.end() && RayPacket::next_to(rays[i], rays[i + 1], spread);
                if (pair && stats.empty() && counts.empty()) {
                    std::size_t j = accel.packet_end(rays.first(r.end()), i, spread);
                    for (std::size_t k = i + 1; k < j; ++k)
                        if (!valid_ray(rays[k])) {
                            j = k;  // the bad ray is the loop's to report
                            break;
                        }
                    if (j - i >= std::size_t(TriangleBvh::kPacketMinLanes)) {
                        Hit packet[RayPacket::kLanes];
                        accel.intersect_packet<mode>(rays.subspan(i, j - i), packet);
                        for (std::size_t k = i; k < j; ++k) hits(k, packet[k - i]);
                        i = j - 1;
                        continue;
                    }
                }
            }
            std::uint32_t* count = counts.empty() ? nullptr : &counts[i];
            if (stats.empty()) {
                NoStats none;
                hits(i, accel.intersect<mode>(rays[i], none, count));
            } else {
                stats[i] = TraversalStats{};
                hits(i, accel.intersect<mode>(rays[i], stats[i], count));
            }
        }
        if (!valid) all_valid = false;
    });
    return all_valid;
}

template <Mode mode>
void trace_coherent(const TriangleBvh& accel, std::span<const Ray> rays, const HitSink& hits) {
    const std::vector<std::uint32_t> order = morton_order(rays);
    const std::size_t n = rays.size();
    // The rays side by side in that order (one pass of scattered reads, many in flight at once);
    // a block's answers go straight to their places in the caller's order.
    detail::ScratchArray<Ray> sorted(n);
    gather(rays, std::span<const std::uint32_t>(order), sorted.data());
    constexpr std::size_t kBlock = 256;
    // Neighbours in the order that share a direction go as packets (intersect_run).
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, kBlock), [&](const auto& r) {
        Hit answers[kBlock];
        for (std::size_t b = r.begin(); b < r.end(); b += kBlock) {
            const std::size_t m = std::min(kBlock, r.end() - b);
            accel.intersect_run<mode>(std::span<const Ray>(sorted.data() + b, m), answers);
            for (std::size_t j = 0; j < m; ++j) hits(order[b + j], answers[j]);
        }
    });
}

}  // namespace

void TriangleBvh::intersect(std::span<const Ray> rays, Mode mode, HitSink hits,
                            std::span<TraversalStats> stats, std::span<std::uint32_t> hit_counts, int threads,
                            RayOrder order) const {
    if (hits.size() != rays.size() || (!stats.empty() && stats.size() != rays.size()) ||
        (!hit_counts.empty() && hit_counts.size() != rays.size()))
        throw std::invalid_argument("intersect: output arrays must be as long as the ray batch");
    if (order == RayOrder::coherent && stats.empty() && hit_counts.empty() && mode != Mode::all) {
        validate_rays(rays);
        detail::run_with_threads(threads, [&] {
            if (mode == Mode::closest) trace_coherent<Mode::closest>(*this, rays, hits);
            else trace_coherent<Mode::any>(*this, rays, hits);
        });
        return;
    }
    bool valid = true;
    detail::run_with_threads(threads, [&] {
        switch (mode) {
            case Mode::closest: valid = trace_batch<Mode::closest>(*this, rays, hits, stats, hit_counts); break;
            case Mode::any: valid = trace_batch<Mode::any>(*this, rays, hits, stats, hit_counts); break;
            case Mode::all: valid = trace_batch<Mode::all>(*this, rays, hits, stats, hit_counts); break;
        }
    });
    if (!valid) validate_rays(rays);  // throws, naming the first bad ray
}

}  // namespace bvhlab
