// The original program's behaviours, each reproduced on its own so that the published figures
// can be rerun and each approximation removed one at a time (docs/reproduction.md). None of
// them is exact; bvhlab's defaults are. What the original did is taken from its public source
// (Falcone and Gribaudo's ProjectedAreaHeuristic program, Apache-2.0).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "bvhlab/area.h"
#include "bvhlab/build.h"
#include "bvhlab/geometry.h"
#include "bvhlab/mesh.h"

namespace bvhlab {

// The original's PAH probability: the box's silhouette, its corners projected without
// clipping (a corner behind a point area's eye lands mirrored), intersected with the window
// the way the original intersected convex polygons (corners inside each other, edge crossings
// accepted within 0.01 of both segments, sorted by angle about their mean), over the window's
// area, at most 1. A point area's eye inside the box's slabs sees no silhouette: 0. A plane
// area's direction components within 0.01 of zero count as zero. Point areas project through
// the image window (tan of half the fields of view), whatever their ray distribution.
[[nodiscard]] double paper_probability(const InfluenceArea& area, const Aabb& box);

// The original's builder: every node tries bins - 2 planes at lo + i (hi - lo) / bins of its
// box (i = 1 .. bins - 2), triangles going left when their `centres` (vertex means) lie below
// the plane; each child costs C_tri n P as if it were a leaf, with P at most 1 (SAH: SA over
// SA of the root); orientations are tried as SPFH or LSPH order them, the root only its first
// (its parent's P is unbounded); a node whose planes all leave one side empty is a leaf. The
// fallback (an orientation below split_plane_quality_threshold, the best split so far above
// the acceptable ratio) replaces the split with SAH on the longest axis, or the second longest
// where the longest was the one just tried. Leaves follow `params` (always_split and
// max_triangles_per_leaf = 1: split down to one triangle, as the original). TriangleBvh keeps
// degenerate (zero-area) triangles in such a tree, as the original did. P is the
// original's (paper_probability) when params.paper_probability, else the area's exact one.
// Three rules can be turned back to bvhlab's builder: paper_root_orientation (off: the root's
// P_father is its own P, so its loop runs as any node's), paper_fallback_axis (off: the
// fallback splits the longest axis that has a plane with triangles on both sides),
// paper_planes (off: bins - 1 planes over the bounds of the node's centres).
[[nodiscard]] Bvh paper_build(std::span<const Aabb> boxes, std::span<const Vec3> centres, const BuildParams& params,
                              const InfluenceArea* area, BuildObserver* observer = nullptr);

// The original's top-level octree over one or more areas: the root is the box around the
// volumes; a cell is split while some volume meets it without containing it, down to
// `max_depth`; a leaf lists the volumes that contain it and, at the maximum depth, those that
// only meet it. A frustum never contains a cell (the original tested the frustum's own
// corners, which lie on its boundary). A point is looked up by descending into the child on
// its side of each cell's centre (strictly greater goes up), after a 0.01 test against the
// root's box: the volumes a point is "in" are its leaf's list, not the volumes themselves.
class PaperOctree {
public:
    PaperOctree(std::span<const InfluenceArea* const> areas, int max_depth);

    // The areas listed by the leaf that holds p (none outside the root), in increasing order.
    [[nodiscard]] std::span<const std::uint32_t> lookup(const Vec3& p) const;
    // The faces the original gave area `area`'s local BVH: those with a vertex in a leaf that
    // lists it.
    [[nodiscard]] std::vector<std::uint32_t> select(const Mesh& mesh, std::uint32_t area) const;
    [[nodiscard]] std::size_t node_count() const { return nodes_.size(); }

private:
    struct Node {
        Aabb box;
        std::int32_t children = -1;  // first of eight, or -1 for a leaf
        std::uint32_t list = 0;      // into offsets_ (leaves)
    };
    void build(std::uint32_t index, const std::vector<std::uint32_t>& meeting, const std::vector<std::uint32_t>& inside,
               int depth, int max_depth);

    std::vector<const InfluenceArea*> areas_;
    std::vector<Node> nodes_;
    std::vector<std::uint32_t> entries_;
    std::vector<std::uint32_t> offsets_{0};
};

}  // namespace bvhlab
