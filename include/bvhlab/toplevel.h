// Top-level indices over influence volumes: which areas' volumes contain a point.
// Every kind answers exactly; they differ in what a lookup costs.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "bvhlab/area.h"
#include "bvhlab/errors.h"
#include "bvhlab/geometry.h"

namespace bvhlab {

enum class IndexKind { list, octree, grid, kdtree };
inline constexpr std::array<const char*, 4> kIndexKindNames = {"list", "octree", "grid", "kdtree"};

[[nodiscard]] IndexKind parse_index_kind(const std::string& name);  // throws on unknown

struct IndexParams {
    static constexpr int kMaxDepth = 12, kMaxResolution = 256;
    int max_depth = 5;        // octree and kdtree: 0 .. kMaxDepth
    int resolution = 16;      // grid cells per axis: 1 .. kMaxResolution
    double tolerance = 0;     // a point within this of each of a volume's planes counts as in it
};

struct IndexStats {
    std::size_t nodes = 0, leaves = 0, bytes = 0;
};

// A leaf cell of an index: a box (for the kdtree, the bounding box of its convex region),
// how many areas it lists, and how many of those contain the whole cell (no test needed).
struct IndexCell {
    Aabb box;
    std::uint32_t listed = 0;
    std::uint32_t certain = 0;
};

// What one lookup cost.
struct LookupStats {
    std::uint32_t nodes_visited = 0;  // index nodes or cells touched
    std::uint32_t volume_tests = 0;   // point-in-volume tests
};

class TopLevelIndex {
public:
    virtual ~TopLevelIndex() = default;
    // Writes to `out` (room for every area) the indices of the areas whose closed volume
    // contains p, in increasing order, and returns how many there are.
    virtual std::size_t lookup(const Vec3& p, std::uint32_t* out, LookupStats& stats) const = 0;
    [[nodiscard]] virtual IndexStats stats() const = 0;
    // The leaf cells, for viewing and study (a list index is one cell: the volumes' bounds).
    [[nodiscard]] virtual std::vector<IndexCell> cells() const = 0;
};

// Builds an index over `areas` (which must outlive it).
[[nodiscard]] std::unique_ptr<TopLevelIndex> make_index(IndexKind kind, std::span<const InfluenceArea* const> areas,
                                                        const IndexParams& params = {});

}  // namespace bvhlab
