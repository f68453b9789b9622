// Packets of rays through a wide tree (TriangleBvh::intersect_packet, intersect_run): the loop of
// traverse.h with a packet in place of a ray. A node's children are culled all at once on the
// packet's bounds (RayPacket::candidates), and those left are tested one at a time against every
// lane (RayPacket::meet); each child met by some lane is visited with the lanes that met it,
// nearest first by the nearest lane's entry distance; a leaf's triangles are tested one at a time
// against every lane (RayPacket::intersect). Each lane culls with its own segment, so it meets
// exactly the boxes it meets alone, and its closest hit (ties to the smaller index) is the
// single ray's, whatever the order. Where few lanes are left in a subtree, each goes on alone.
#include <algorithm>
#include <bit>

#include "bvhlab/ray_packet.h"
#include "bvhlab/triangle_bvh.h"

namespace bvhlab {

namespace {

using F = RayPacket::F;
using I = RayPacket::I;
constexpr int K = RayPacket::kLanes;

// The lanes of a bit mask, as a vector mask.
[[nodiscard]] I lanes_of(unsigned bits) {
    I bit;
    for (int i = 0; i < K; ++i) bit[i] = std::int32_t(1) << i;
    I b;
    for (int i = 0; i < K; ++i) b[i] = std::int32_t(bits);
    return (b & bit) != 0;
}

// A subtree some lanes still have to visit: its entry (count 0: node `first`), the lanes that
// met its box and their entry distances.
struct PacketEntry {
    F t;
    std::uint32_t first, count;
    unsigned lanes;
    float nearest;  // the smallest entry distance of those lanes
};

}  // namespace

template <Mode mode, int N>
void TriangleBvh::walk_from(const WideBvh<N>& tree, const Ray& ray, TraversalEntry from, Record<mode>& record) const {
    NoStats stats;
    Deferred<LeafRay> shear;
    const auto prefetch = [&](std::uint32_t first, std::uint32_t) { __builtin_prefetch(packets_.data() + first); };
    const detail::WideNodes<N, decltype(prefetch)> nodes(tree, ray, prefetch);
    auto leaf = [&](std::uint32_t first, std::uint32_t count, float& tmax) {
        if (!shear) shear.emplace(ray);
        return wide_leaf<mode>(*shear, ray.tmin, first, count, tmax, stats, record);
    };
    detail::walk<mode>(nodes, from, ray.tmin, ray.tmax, stats, leaf);
}

template <Mode mode, int N>
void TriangleBvh::trace_packet(const WideBvh<N>& tree, const Ray* rays, int count, Hit* hits) const {
    static_assert(mode == Mode::closest || mode == Mode::any);
    const RayPacket packet(rays, count);
    F tmax, hit_t = splat<K>(kInf), hit_u = splat<K>(0.0f), hit_v = splat<K>(0.0f);
    I hit_prim;
    for (int i = 0; i < K; ++i) {
        tmax[i] = rays[i < count ? i : 0].tmax;
        hit_prim[i] = -1;
    }
    unsigned active = packet.used;  // lanes still searching (any mode: those without a hit)
    F far = RayPacket::far_ends(tmax);
    float far_hi = RayPacket::largest(far);
    // Lane `lane` of the packet's answers as a record, and back.
    const auto record_of = [&](int lane) {
        Record<mode> r;
        r.hit = {hit_t[lane], hit_prim[lane], hit_u[lane], hit_v[lane]};
        return r;
    };
    const auto keep = [&](int lane, const Record<mode>& r) {
        hit_t[lane] = r.hit.t;
        hit_prim[lane] = r.hit.prim;
        hit_u[lane] = r.hit.u;
        hit_v[lane] = r.hit.v;
        if (mode == Mode::closest && r.hit.found()) tmax[lane] = r.hit.t;
        if (mode == Mode::any && r.hit.found()) active &= ~(1u << lane);
    };
    // The few lanes left in a subtree go on alone, each from where the packet is.
    const auto alone = [&](const PacketEntry& e, unsigned lanes) {
        for (; lanes != 0; lanes &= lanes - 1) {
            const int lane = std::countr_zero(lanes);
            Ray r = rays[lane];
            r.tmax = tmax[lane];
            Record<mode> rec = record_of(lane);
            walk_from<mode>(tree, r, TraversalEntry{e.first, e.count, e.t[lane]}, rec);
            keep(lane, rec);
        }
        far = RayPacket::far_ends(tmax);
        far_hi = RayPacket::largest(far);
    };
    const auto leaf = [&](std::uint32_t first, std::uint32_t tri_count, unsigned lanes) {
        const std::uint32_t end = first + (tri_count + TrianglePacket::kLanes - 1) / TrianglePacket::kLanes;
        for (std::uint32_t k = first; k < end && lanes != 0; ++k) {
            const TrianglePacket& p = packets_[k];
            for (int j = 0; j < TrianglePacket::kLanes && lanes != 0; ++j) {
                const std::int32_t prim = p.prim[j];
                if (prim < 0) break;  // unused lanes come last
                const RayPacket::Result r = packet.intersect(p, j, tmax);
                const unsigned hit = r.hits & lanes;
                if (hit != 0) {
                    const I h = lanes_of(hit);
                    const I p_lanes = I{} + prim;
                    // Record's rule, lane by lane: nearer, or as near and a smaller index.
                    const I nearer = (r.t < hit_t) | ((r.t == hit_t) & (p_lanes < hit_prim));
                    const I take = mode == Mode::any ? h : h & nearer;
                    hit_t = take ? r.t : hit_t;
                    hit_u = take ? r.u : hit_u;
                    hit_v = take ? r.v : hit_v;
                    hit_prim = take ? p_lanes : hit_prim;
                    if constexpr (mode == Mode::closest) tmax = take ? r.t : tmax;
                    if constexpr (mode == Mode::any) {
                        active &= ~hit;
                        lanes &= ~hit;
                    }
                }
                for (unsigned s = r.scalar & lanes; s != 0; s &= s - 1) {
                    const int lane = std::countr_zero(s);
                    const TriangleRay scalar(rays[lane]);
                    float t, u, v;
                    float lane_tmax = tmax[lane];
                    if (!scalar.intersect(p.triangle(j), rays[lane].tmin, lane_tmax, t, u, v)) continue;
                    Record<mode> rec = record_of(lane);
                    (void)rec(t, u, v, prim, lane_tmax);
                    keep(lane, rec);
                    if (mode == Mode::any) lanes &= ~(1u << lane);
                }
            }
        }
        if constexpr (mode == Mode::closest) {
            far = RayPacket::far_ends(tmax);
            far_hi = RayPacket::largest(far);
        }
    };

    PacketEntry stack[kTraversalStackSize * (N - 1)];
    int size = 0;
    PacketEntry current{packet.tmin, 0, 0, active, 0.0f};
    while (true) {
        if (current.count > 0) {
            leaf(current.first, current.count, current.lanes);
        } else {
            // Each child some lane meets goes onto the stack, far to near by its nearest lane
            // (an insertion sort of a few), so that the nearest is visited next.
            const WideNode<N>& node = tree.nodes[current.first];
            const int base = size;
            for (unsigned some = packet.candidates(node.bounds, far_hi); some != 0; some &= some - 1) {
                const int c = std::countr_zero(some);
                F t;
                const unsigned lanes = packet.meet(node.bounds, c, far, t) & current.lanes;
                if (lanes == 0) continue;
                const float nearest = RayPacket::smallest(lanes_of(lanes) ? t : splat<K>(kInf));
                const PacketEntry e{t, node.first[c], node.count[c], lanes, nearest};
                int j = size++;
                for (; j > base && stack[j - 1].nearest < e.nearest; --j) stack[j] = stack[j - 1];
                stack[j] = e;
                if (e.count != 0) {
                    __builtin_prefetch(packets_.data() + e.first);
                } else {
                    const char* line = reinterpret_cast<const char*>(tree.nodes.data() + e.first);
                    for (std::size_t b = 0; b < sizeof(WideNode<N>); b += 64) __builtin_prefetch(line + b);
                }
            }
        }
        // The next subtree some lane still has to visit: its lanes whose segment still reaches
        // it (closest mode: entry within the far end of the nearest hit so far, ties kept).
        bool next = false;
        while (size > 0) {
            current = stack[--size];
            current.lanes &= active;
            if constexpr (mode == Mode::closest)
                current.lanes &= mask_bits<K>(~(current.t > BoxRay::far_distances(tmax)));
            if (current.lanes == 0) continue;
            if (std::popcount(current.lanes) < kPacketMinLanes) {
                alone(current, current.lanes);
                continue;
            }
            next = true;
            break;
        }
        if (!next) break;
    }
    for (int i = 0; i < count; ++i) hits[i] = {hit_t[i], hit_prim[i], hit_u[i], hit_v[i]};
}

float TriangleBvh::packet_spread() const {
#if !defined(__AVX__)
    // Packets only pay where eight floats are one register: compiled for SSE alone, each of a
    // packet's lane operations takes two instructions and the leaf's shear four (in double), and
    // the bunny's orthographic grids ran at 0.38x the single rays' speed (docs/isa.md).
    return 0;
#endif
    if (width_ == 2 || bvh_.nodes.empty()) return 0;
    const Aabb box = bvh_.nodes[0].bounds();
    return kPacketSpread * std::max({box.hi.x - box.lo.x, box.hi.y - box.lo.y, box.hi.z - box.lo.z});
}

std::size_t TriangleBvh::packet_end(std::span<const Ray> rays, std::size_t i, float spread) const {
    std::size_t j = i + 1;
    if (!(spread > 0) || j == rays.size() || !RayPacket::next_to(rays[i], rays[j], spread)) return j;
    Vec3 lo = rays[i].org, hi = lo;
    for (; j < rays.size() && j - i < std::size_t(K) && RayPacket::joins(rays[i], rays[j]); ++j) {
        const Vec3 o = rays[j].org;
        lo = {std::min(lo.x, o.x), std::min(lo.y, o.y), std::min(lo.z, o.z)};
        hi = {std::max(hi.x, o.x), std::max(hi.y, o.y), std::max(hi.z, o.z)};
        if (!(std::max({hi.x - lo.x, hi.y - lo.y, hi.z - lo.z}) <= spread)) break;
    }
    return j;
}

template <Mode mode>
void TriangleBvh::intersect_packet(std::span<const Ray> rays, Hit* hits) const {
    const bool packet = width_ != 2 && !rays.empty() && rays.size() <= std::size_t(K) &&
                        std::all_of(rays.begin(), rays.end(), [&](const Ray& r) { return RayPacket::joins(rays[0], r); });
    if (!packet) {  // not one packet's rays: each alone
        NoStats none;
        for (std::size_t i = 0; i < rays.size(); ++i) hits[i] = intersect<mode>(rays[i], none);
    } else if (width_ == 4) {
        trace_packet<mode>(wide4_, rays.data(), int(rays.size()), hits);
    } else {
        trace_packet<mode>(wide8_, rays.data(), int(rays.size()), hits);
    }
}

template <Mode mode>
void TriangleBvh::intersect_run(std::span<const Ray> rays, Hit* hits) const {
    NoStats none;
    const float spread = packet_spread();
    for (std::size_t i = 0; i < rays.size();) {
        const std::size_t j = packet_end(rays, i, spread);
        if (j - i < std::size_t(kPacketMinLanes)) {
            for (; i < j; ++i) hits[i] = intersect<mode>(rays[i], none);
            continue;
        }
        // packet_end made a packet of these: no need to check them again.
        if (width_ == 4) trace_packet<mode>(wide4_, rays.data() + i, int(j - i), hits + i);
        else trace_packet<mode>(wide8_, rays.data() + i, int(j - i), hits + i);
        i = j;
    }
}

template void TriangleBvh::intersect_packet<Mode::closest>(std::span<const Ray>, Hit*) const;
template void TriangleBvh::intersect_packet<Mode::any>(std::span<const Ray>, Hit*) const;
template void TriangleBvh::intersect_run<Mode::closest>(std::span<const Ray>, Hit*) const;
template void TriangleBvh::intersect_run<Mode::any>(std::span<const Ray>, Hit*) const;

}  // namespace bvhlab
