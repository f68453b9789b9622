// Packet traversal of wide trees: up to kPacketSize rays with one direction (a plane area's rays, a
// plane wave, sun rays, an orthographic camera) and one sign of tmin walk one tree together.
// Interior nodes are tested once for the whole packet, with an interval bound on the rays'
// slab distances (every child any ray's own test would meet is met); a leaf is tested ray by
// ray with exactly BoxRay's arithmetic, and its triangles only for the rays whose own test
// meets it. So each ray tests a superset of the leaves its single-ray traversal visits, and
// gets the same answer (docs/packets.md).
#pragma once

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>

#include "bvhlab/geometry.h"
#include "bvhlab/intersect.h"
#include "bvhlab/lanes.h"
#include "bvhlab/traverse.h"
#include "bvhlab/wide_bvh.h"

namespace bvhlab {

// Rays a packet: one lane each, sixteen where AVX-512 holds them in one register (measured
// 10-25% faster than eight on a plane area's rays), eight elsewhere.
#if defined(__AVX512F__)
inline constexpr int kPacketSize = 16;
#else
inline constexpr int kPacketSize = 8;
#endif

// May the two rays share a packet? The same direction, to the bit (signs of zeros included),
// and the same sign of tmin.
[[nodiscard]] inline bool same_packet(const Ray& a, const Ray& b) {
    for (int k = 0; k < 3; ++k)
        if (a.dir[k] != b.dir[k] || std::signbit(a.dir[k]) != std::signbit(b.dir[k])) return false;
    return (a.tmin < 0) == (b.tmin < 0);
}

// Up to kPacketSize rays that may share a packet: BoxRay's per-ray data (one set of
// reciprocals), the origins and segments lane by lane, and the origins' bounds over the lanes
// for the packet's interval test.
struct RayPacket {
    using F = Lanes<kPacketSize>::F;
    F org[3], tmin, tmax;
    float inv_dir[3], inv_dir_far[3];
    unsigned lanes = 0;  // the lanes that hold rays
    bool behind = false;
    int near_row[3];  // row of WideNode::bounds holding the near plane of axis k
    float org_lo[3], org_hi[3];

    // `rays[i]` for the lanes set in `lanes`, which must pairwise pass same_packet.
    RayPacket(const Ray* rays, unsigned lanes_in) : lanes(lanes_in) {
        const int lead = std::countr_zero(lanes);
        const BoxRay first(rays[lead]);
        behind = first.behind;
        for (int k = 0; k < 3; ++k) {
            inv_dir[k] = first.inv_dir[k];
            inv_dir_far[k] = first.inv_dir_far[k];
            near_row[k] = 2 * k + int(std::signbit(first.inv_dir[k]));
            org_lo[k] = org_hi[k] = first.org[k];
        }
        for (int lane = 0; lane < kPacketSize; ++lane) {
            // Lanes without a ray repeat the first one (so the bounds stay tight) and stay inactive.
            const Ray& r = rays[(lanes >> lane & 1) ? lane : lead];
            for (int k = 0; k < 3; ++k) {
                org[k][lane] = r.org[k];
                org_lo[k] = std::min(org_lo[k], r.org[k]);
                org_hi[k] = std::max(org_hi[k], r.org[k]);
            }
            tmin[lane] = r.tmin;
            tmax[lane] = r.tmax;
        }
    }

    // The lanes whose segment [tmin, tmax] meets the box (lo, hi per axis): lane by lane the
    // arithmetic of BoxRay::enter, so each bit is that test's answer.
    [[nodiscard]] unsigned meet(const float lo[3], const float hi[3]) const {
        F t0 = tmin, t1 = BoxRay::far_distances(tmax);
        for (int k = 0; k < 3; ++k) {
            const bool negative = near_row[k] & 1;
            const F near_plane = splat<kPacketSize>(negative ? hi[k] : lo[k]);
            const F far_plane = splat<kPacketSize>(negative ? lo[k] : hi[k]);
            const F tn = (near_plane - org[k]) * splat<kPacketSize>(inv_dir[k]);
            const F tf = behind ? BoxRay::far_distances((far_plane - org[k]) * splat<kPacketSize>(inv_dir[k]))
                                : (far_plane - org[k]) * splat<kPacketSize>(inv_dir_far[k]);
            t0 = tn > t0 ? tn : t0;
            t1 = tf < t1 ? tf : t1;
        }
        return lanes & mask_bits<kPacketSize>(t0 <= t1);
    }
};

namespace detail {

// Bounds over the lanes of d * s, d in [d_lo, d_hi] and s one reciprocal (possibly infinite):
// each bounds every lane's rounded product, since rounding is monotone. A NaN (0 * inf) means
// some lane's product may be NaN, which BoxRay ignores: the bound is then no bound (-inf below,
// +inf above).
template <int N, bool lower>
[[nodiscard]] inline typename Lanes<N>::F product_bound(typename Lanes<N>::F d_lo, typename Lanes<N>::F d_hi,
                                                        float s) {
    using F = typename Lanes<N>::F;
    const F a = d_lo * splat<N>(s), b = d_hi * splat<N>(s);
    const F m = lower ? (a < b ? a : b) : (a > b ? a : b);
    return ((a == a) & (b == b)) ? m : splat<N>(lower ? -kInf : kInf);
}

// The packet's test of a node's N child boxes: child i is met when some lane's own BoxRay test
// could meet it. `t_enter` is a lower bound on every lane's entry distance.
template <int N>
[[nodiscard]] inline unsigned packet_meet(const RayPacket& p, const WideNode<N>& node, float tmin, float tmax,
                                          typename Lanes<N>::F& t_enter) {
    using F = typename Lanes<N>::F;
    F t0 = splat<N>(tmin), t1 = splat<N>(BoxRay::far_distance(tmax));
    for (int k = 0; k < 3; ++k) {
        const F near_plane = load_lanes<N>(node.bounds[p.near_row[k]]);
        const F far_plane = load_lanes<N>(node.bounds[p.near_row[k] ^ 1]);
        // (plane - origin) over the lanes: [plane - org_hi, plane - org_lo], rounded monotonically.
        const F n_lo = near_plane - splat<N>(p.org_hi[k]), n_hi = near_plane - splat<N>(p.org_lo[k]);
        const F f_lo = far_plane - splat<N>(p.org_hi[k]), f_hi = far_plane - splat<N>(p.org_lo[k]);
        const F tn = product_bound<N, true>(n_lo, n_hi, p.inv_dir[k]);
        const F tf = p.behind ? BoxRay::far_distances(product_bound<N, false>(f_lo, f_hi, p.inv_dir[k]))
                              : product_bound<N, false>(f_lo, f_hi, p.inv_dir_far[k]);
        t0 = tn > t0 ? tn : t0;
        t1 = tf < t1 ? tf : t1;
    }
    t_enter = t0;
    return mask_bits<N>((t0 <= t1) & (t0 < splat<N>(kInf)));
}

}  // namespace detail

// Walks `bvh` with the packet's active lanes. `leaf(first, count, lanes)` handles a leaf for
// the lanes (bits) whose own box test meets it: it may lower those lanes' packet.tmax (closest
// mode) and returns the lanes that are finished (any mode: they found a hit).
template <Mode mode, int N, class Leaf>
void traverse_packet(const WideBvh<N>& bvh, RayPacket& packet, Leaf&& leaf) {
    static_assert(mode != Mode::all, "all-hits traversals are single rays (their counters are the cost model's)");
    if (bvh.nodes.empty()) return;
    const float root_lo[3] = {bvh.root.bounds().lo.x, bvh.root.bounds().lo.y, bvh.root.bounds().lo.z};
    const float root_hi[3] = {bvh.root.bounds().hi.x, bvh.root.bounds().hi.y, bvh.root.bounds().hi.z};
    unsigned active = packet.meet(root_lo, root_hi);
    if (active == 0) return;
    float tmin = kInf;
    for (int lane = 0; lane < kPacketSize; ++lane)
        if (packet.lanes >> lane & 1) tmin = std::min(tmin, packet.tmin[lane]);
    // The farthest tmax of the active lanes: what the packet's interior tests and culling use.
    const auto farthest = [&] { return max_lane<kPacketSize>(select_lanes<kPacketSize>(active, packet.tmax, -kInf)); };
    float tmax = farthest();

    // Sixteen bytes, so that sorting a node's children moves little.
    struct Entry {
        std::uint32_t first, count;  // as TraversalEntry
        float t;                     // a lower bound on the lanes' entry distances
        std::uint32_t where;         // where a leaf's box is stored: parent node * N + slot
    };
    Entry stack[kTraversalStackSize * (N - 1)];
    int size = 0;
    Entry current{0, 0, tmin, 0};
    const WideNode<N>* nodes = bvh.nodes.data();
    while (true) {
        if (current.count > 0) {
            const WideNode<N>& p = nodes[current.where / N];
            const std::uint32_t slot = current.where % N;
            const float lo[3] = {p.bounds[0][slot], p.bounds[2][slot], p.bounds[4][slot]};
            const float hi[3] = {p.bounds[1][slot], p.bounds[3][slot], p.bounds[5][slot]};
            const unsigned lanes = active & packet.meet(lo, hi);
            if (lanes != 0) {
                const unsigned done = leaf(current.first, current.count, lanes);
                if constexpr (mode == Mode::any) {
                    active &= ~done;
                    if (active == 0) return;
                }
                if constexpr (mode == Mode::closest) tmax = farthest();
            }
        } else {
            const WideNode<N>& node = nodes[current.first];
            typename Lanes<N>::F t;
            unsigned hit = detail::packet_meet<N>(packet, node, tmin, tmax, t);
            const int base = size;
            for (; hit != 0; hit &= hit - 1) {
                const int i = std::countr_zero(hit);
                stack[size++] = {node.first[i], node.count[i], t[i], current.first * N + std::uint32_t(i)};
                if (node.count[i] == 0) __builtin_prefetch(nodes + node.first[i]);
            }
            if constexpr (mode == Mode::closest) detail::sort_far_to_near(stack, base, size);
        }
        if (!detail::pop_nearer<mode>(stack, size, BoxRay::far_distance(tmax), current)) return;
    }
}

}  // namespace bvhlab
