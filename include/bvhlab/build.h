// Top-down binned construction over primitive boxes. The builder knows
// boxes, not triangles, so it serves any primitive; what varies is plugged in: the cost (SAH,
// or PAH under an influence area), the choice of split orientation (every axis, LSPH or SPFH),
// the fallback, and the stop criteria. Parameter names are the paper's.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>

#include "bvhlab/area.h"
#include "bvhlab/bvh.h"
#include "bvhlab/errors.h"
#include "bvhlab/geometry.h"
#include "bvhlab/wide_bvh.h"

namespace bvhlab {

enum class Heuristic {
    sah,     // P(box) = SA(box) / SA(root)
    pah,     // P(box) = the influence area's exact hit probability
    custom,  // P(box) from a BoxProbabilityFunction the caller gives (a heuristic being prototyped)
};
inline constexpr std::array<const char*, 3> kHeuristicNames = {"sah", "pah", "custom"};

// A heuristic given as a function: out[i] = P(boxes[i]), the probability that a ray of the
// distribution the tree is built for meets the box (any non-negative weight does: the builder
// compares weighted sums). The builder calls it with batches (the candidate children of one
// axis' sweep), from its worker threads: it must be safe to call concurrently, or the build
// must run on one thread. docs/extending.md shows how a heuristic becomes a built-in one.
using BoxProbabilityFunction = std::function<void(std::span<const Aabb> boxes, std::span<double> out)>;

enum class Orientation {
    all,      // every axis; the cheapest split wins
    longest,  // LSPH: axes by length, longest first
    facing,   // SPFH: axes by how parallel their planes are to the area's rays
};
inline constexpr std::array<const char*, 3> kOrientationNames = {"all", "longest", "facing"};

// How a node was made.
enum class SplitStrategy : std::uint8_t {
    leaf,       // not split
    heuristic,  // the cost under the chosen heuristic and orientations
    fallback,   // SAH on the longest axis (past max_non_fallback_levels, or no acceptable orientation)
    median,     // object median: the centroids cannot be binned apart
    reinsertion,  // made by the optimisation after the build: the new parent of a moved subtree
    spatial,    // a spatial split under the heuristic: primitives across the plane go to both sides
};
inline constexpr std::array<const char*, 6> kSplitStrategyNames = {"leaf",        "heuristic", "fallback",
                                                                   "median",      "reinsertion", "spatial"};

// For spatial splits: the boxes of the parts of primitive `prim` either side of the plane
// x[axis] = position, within `box` (the part of the primitive a reference stands for). Each
// must hold every point of the primitive inside `box` on its side (rounded outwards: a box
// that missed a sliver of the primitive would make the tree miss hits there); a side the
// primitive does not reach is an empty box. The builder calls it from its worker threads.
using ReferenceSplitter =
    std::function<void(std::uint32_t prim, const Aabb& box, int axis, float position, Aabb& left, Aabb& right)>;

// Presets of the build's speed against the tree's quality, as Embree's build qualities: `fast`
// (8 bins, leaves of up to 8 primitives), `medium` (the defaults), `high` (spatial splits and 3
// rounds of reinsertion). docs/design.md gives what each measured.
enum class Quality { fast, medium, high };
inline constexpr std::array<const char*, 3> kQualityNames = {"fast", "medium", "high"};

struct BuildParams {
    Heuristic heuristic = Heuristic::sah;
    Orientation orientation = Orientation::all;
    int bins = 32;                    // candidate split planes per axis are bins - 1
    int max_triangles_per_leaf = 2;   // a node with at most this many primitives is a leaf
    int max_leaf_size = 8;            // a node with more primitives is always split
    bool always_split = false;        // never weigh a split against a leaf (the paper's builder)
    float max_leaf_cost = 0;          // a node is a leaf when C_tri n P <= this (0: off)
    float max_leaf_area = 0;          // ... when its surface area <= this (0: off)
    float max_leaf_hit_probability = 0;  // ... when its P <= this (0: off)
    int max_levels = 100;             // nodes at this depth are leaves (root: depth 0)
    int max_non_fallback_levels = 100;   // from this depth on, only fallback splits
    float split_plane_quality_threshold = 0.4f;
    float acceptable_children_father_hit_probability_ratio = 1.3f;
    float excellent_children_father_hit_probability_ratio = 0.9f;
    // PAH only: the build's probability is (1 - w) P_area + w SA / SA_root, a regularisation
    // towards SAH (0: pure PAH). Predicted costs stay pure PAH.
    float sah_weight = 0;
    CostConstants costs;
    // Spatial splits (Stich, Friedrich and Dietrich 2009): where the best object split's children
    // overlap by more than spatial_alpha (P of the overlap over P of the root), planes that cut
    // primitives are weighed too, and the primitives they cut are referenced on both sides,
    // clipped to each; at most reference_budget * n extra references in all. Needs a
    // ReferenceSplitter (TriangleBvh gives one).
    bool spatial_splits = false;
    float spatial_alpha = 1e-3f;  // Stich et al.'s 1e-5 took twice the time for no gain (docs/design.md)
    float reference_budget = 1.0f;
    // Rounds of reinsertion after the top-down build (reinsert.h): subtrees moved where the
    // build's own P says the tree costs less. 0: off.
    int optimize = 0;
    // The original program's behaviours (paper.h, docs/reproduction.md): its PAH probability
    // (in the build and in the collapse), and its builder in place of this one, with three of
    // its rules that can each be turned back to this builder's: the root's single orientation,
    // the fallback's second-longest axis, the planes over the node's box.
    bool paper_probability = false;
    bool paper_splits = false;
    bool paper_root_orientation = true;
    bool paper_fallback_axis = true;
    bool paper_planes = true;
    std::size_t parallel_threshold = 4096;  // nodes at least this large bin and recurse in parallel
    // Children per node of the tree that is traced: 2 (the built tree itself), or 4 or 8 (the
    // built tree collapsed into a wide one, see wide_bvh.h). The default is the fastest here.
    int width = kDefaultWidth;
    CollapseParams collapse;  // for width 4 and 8

#if defined(__AVX__)
    static constexpr int kDefaultWidth = 8;
#else
    static constexpr int kDefaultWidth = 4;
#endif

    // Throws ParameterError naming the offending field and value.
    void validate() const;

    // The default parameters with a quality preset's changes.
    [[nodiscard]] static BuildParams preset(Quality quality);
};

// What an observer learns of each node (in depth-first order, after the build).
struct NodeInfo {
    std::uint32_t index = 0;  // into Bvh::nodes
    int depth = 0;
    Aabb bounds;
    std::uint32_t count = 0;  // primitives below
    bool leaf = false;
    SplitStrategy strategy = SplitStrategy::leaf;
    int orientations_tried = 0;
    int axis = -1, bin = -1;
    double split_cost = 0;  // C_tri (P_L n_L + P_R n_R) of the chosen split, under the heuristic
    double p_father = 0, p_left = 0, p_right = 0;  // under the heuristic
    double seconds = 0;     // time spent on this node (with BVHLAB_NODE_TIMINGS, else 0)
};

class BuildObserver {
public:
    virtual ~BuildObserver() = default;
    virtual void on_node(const NodeInfo&) {}
    virtual void on_finish(const Bvh&) {}
};

// The axes SPFH (`facing`) or LSPH (any other orientation) tries at a node of box `box`, best
// first, and each axis' quality: LSPH, its length over the longest; SPFH, (1 - s_k)^2 with
// s_k = |v_k| / (|v_x| + |v_y| + |v_z|) and v the area's ray direction at the box's centre.
[[nodiscard]] std::array<int, 3> split_orientations(Orientation orientation, const Aabb& box,
                                                    const InfluenceArea* area, std::array<double, 3>& quality);

// The P(box) a build with these parameters weighs splits by (SA / SA(root), or the area's P
// blended towards SAH by sah_weight); the collapse into a wide tree uses it too.
[[nodiscard]] std::function<double(const Aabb&)> build_probability(const BuildParams& params,
                                                                   const InfluenceArea* area, const Aabb& root,
                                                                   const BoxProbabilityFunction* custom = nullptr);

// Builds the binary tree over `boxes` (`width` is TriangleBvh's business); primitives go left
// or right by the centre of their box. PAH and SPFH need the influence area, Heuristic::custom
// the function. The result is the same for every thread count; `threads` <= 0 means all cores.
// With params.spatial_splits a primitive may be referenced by several leaves (prim_ids then
// repeats it); `splitter` clips references.
[[nodiscard]] Bvh build(std::span<const Aabb> boxes, const BuildParams& params = {},
                        const InfluenceArea* area = nullptr, int threads = 0, BuildObserver* observer = nullptr,
                        const BoxProbabilityFunction* custom = nullptr, const ReferenceSplitter* splitter = nullptr);

// A build's large temporary arrays, and a coherent batch's, come from a cache of blocks that
// earlier builds and batches gave back (the largest kept: at most 8 blocks and 256 MB), so that
// repeated builds and batches do not fault in fresh pages each time; this frees the cached
// blocks. Safe to call at any time, from any thread.
void release_build_memory();

}  // namespace bvhlab
