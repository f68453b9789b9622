// An influence area's visibility: how far its rays get before their first hit, over its
// window on a raster, and from it the share of the area's rays that reach a box before their
// first hit (P_reach), the probability a closest-hit traversal's cost model takes in place of
// the all-hits P (docs/visibility.md).
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "bvhlab/area.h"
#include "bvhlab/build.h"
#include "bvhlab/geometry.h"
#include "bvhlab/triangle_bvh.h"

namespace bvhlab {

class Visibility {
public:
    // One ray through the centre of each of resolution x resolution cells of the area's window
    // (InfluenceArea::ray_through), traced for its first hit through `bvh` (a BVH of the mesh
    // the area's rays meet: any tree of it gives the same hits). Throws ParameterError for a
    // resolution below 1 or above 2048 (4 million cell rays, about 300 MB).
    Visibility(const InfluenceArea& area, const TriangleBvh& bvh, int resolution, int threads = 0);
    // The same through a default BVH of the mesh, built for it (Mesh::validate's errors).
    Visibility(const InfluenceArea& area, const Mesh& mesh, int resolution, int threads = 0);

    [[nodiscard]] int resolution() const { return resolution_; }
    // Cell by cell, row by row (window y, then x): the cell's ray, its first hit's t (the
    // segment's end, tmax, where it hits nothing), and its share of the area's rays (the area's
    // measure of the cell; they sum to the measure of the window, 1).
    [[nodiscard]] std::vector<Ray> rays() const;
    [[nodiscard]] const std::vector<float>& depth() const { return depth_; }
    [[nodiscard]] const std::vector<double>& weight() const { return weight_; }

    // P_reach(box): the weight of the cells whose ray enters the box (BoxRay::enter, as the
    // traversal tests it) no later than its first hit. An estimate of the share of the area's
    // rays that meet the box before their first hit, as fine as the raster; a box that no
    // cell's ray meets has none.
    [[nodiscard]] double reach(const Aabb& box) const;
    // P_reach as Heuristic::custom takes it, box by box (the visibility must outlive it).
    [[nodiscard]] BoxProbabilityFunction reach_function() const {
        return [this](std::span<const Aabb> boxes, std::span<double> out) {
            for (std::size_t b = 0; b < boxes.size(); ++b) out[b] = reach(boxes[b]);
        };
    }

    // The cost `bvh` is predicted to have on the area's rays under `mode`: every cell's ray
    // traced through the tree as TriangleBvh::intersect traces a ray (its child order, its
    // culling, where it stops), its measured cost (TraversalStats::cost) weighted by the cell's
    // share. The expected cost is an integral of a ray's cost over the window; this is that
    // integral at the cells' centres. So it holds for closest and any hits, where the order the
    // tree is traversed in decides the cost, as no sum of P_reach over nodes can: P_reach counts
    // the nodes every closest-hit traversal must visit, not those a nearer child's subtree
    // visits past the first hit before it finds it, nor an any-hit traversal's stop before the
    // first hit's node. The tree's own triangles make the hits (a scene's local tree: those the
    // area's volume meets); the depths the visibility holds play no part.
    [[nodiscard]] double traced_cost(const TriangleBvh& bvh, Mode mode, const CostConstants& costs,
                                     int threads = 0) const;

private:
    // Cell c's lower left corner in window coordinates, and the ray through its centre.
    [[nodiscard]] Point2 cell_corner(std::size_t c) const;
    [[nodiscard]] Ray cell_ray(std::size_t c) const;
    struct Tile;
    // Whether no ray of the tile can be let into the box before its segment's end.
    [[nodiscard]] static bool out_of_reach(const Tile& tile, const Aabb& box);

    const InfluenceArea* area_;
    int resolution_;
    double cell_w_, cell_h_;  // a cell's size in window coordinates
    // Each cell ray's box test, set up once for every box `reach` is asked about: BoxRay's
    // data stored per field, cell by cell (and 8 cells of padding), so that `reach` tests 8
    // cells of a row at once.
    struct CellRays {
        std::vector<float> org[3], inv[3], inv_far[3];
        std::vector<std::int32_t> negative[3];  // all ones where the axis' near plane is the box's upper one
        std::vector<float> far;                 // BoxRay::far_distance of the cell's depth
    };
    CellRays cell_rays_;
    // Tiles of kTile x kTile cells (the last of a row or column may be cut short), row by row:
    // the bounds of their rays' origins, the longest direction and the farthest segment end
    // (BoxRay::far_distance of the depth). A box farther from every origin than any of the
    // tile's rays reaches is met by none of them (`reach` skips the tile).
    static constexpr int kTile = 8;
    struct Tile {
        Vec3 org_lo{kInf, kInf, kInf}, org_hi{-kInf, -kInf, -kInf};
        double dir_max = 0;
        float far_max = 0;
    };
    int tiles_per_row_ = 0;
    std::vector<Tile> tiles_;
    std::vector<float> depth_;
    std::vector<double> weight_;
};

}  // namespace bvhlab
