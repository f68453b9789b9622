#include "bvhlab/toplevel.h"

#include "bvhlab/names.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>

namespace bvhlab {
namespace {

// An area listed by a cell: certainly containing the whole cell, or to be tested.
struct Entry {
    std::uint32_t area;
    bool certain;
};

Aabb union_bounds(std::span<const InfluenceArea* const> areas, double tolerance) {
    Aabb b;
    for (const InfluenceArea* a : areas) b.extend(a->bounds());
    const auto pad = float(4 * tolerance);
    b.lo = b.lo - Vec3{pad, pad, pad};
    b.hi = b.hi + Vec3{pad, pad, pad};
    return b;
}

// Lists of entries stored flat: cell i owns entries [offset[i], offset[i + 1]).
struct EntryLists {
    std::vector<Entry> entries;
    std::vector<std::uint32_t> offset{0};

    void add(const std::vector<Entry>& list) {
        entries.insert(entries.end(), list.begin(), list.end());
        offset.push_back(std::uint32_t(entries.size()));
    }
    std::size_t answer(std::size_t cell, std::span<const InfluenceArea* const> areas, const Vec3& p, double tolerance,
                       std::uint32_t* out, LookupStats& stats) const {
        std::size_t n = 0;
        for (std::uint32_t i = offset[cell]; i < offset[cell + 1]; ++i) {
            const Entry& e = entries[i];
            if (!e.certain) ++stats.volume_tests;
            if (e.certain || areas[e.area]->contains(p, tolerance)) out[n++] = e.area;
        }
        return n;
    }
    [[nodiscard]] std::size_t bytes() const { return entries.size() * sizeof(Entry) + offset.size() * sizeof(std::uint32_t); }
    [[nodiscard]] IndexCell cell(std::size_t list, const Aabb& box) const {
        IndexCell c{box, offset[list + 1] - offset[list], 0};
        for (std::uint32_t i = offset[list]; i < offset[list + 1]; ++i) c.certain += entries[i].certain;
        return c;
    }
};

// The entries of a cell, from its parent's: areas that contain the parent stay certain. The
// cell is widened by the tolerance, so that it lists every area a point in it may be near.
std::vector<Entry> classify(Aabb cell, std::span<const InfluenceArea* const> areas, const std::vector<Entry>& from,
                            double tolerance) {
    const auto pad = float(4 * tolerance);
    cell.lo = cell.lo - Vec3{pad, pad, pad};
    cell.hi = cell.hi + Vec3{pad, pad, pad};
    std::vector<Entry> out;
    for (const Entry& e : from) {
        if (e.certain) {
            out.push_back(e);
            continue;
        }
        const InfluenceArea& a = *areas[e.area];
        if (!a.meets(cell)) continue;
        out.push_back({e.area, a.place_strictly(cell) == InfluenceArea::Placement::inside});
    }
    return out;
}

bool inside_box(const Aabb& b, const Vec3& p) {
    return p.x >= b.lo.x && p.y >= b.lo.y && p.z >= b.lo.z && p.x <= b.hi.x && p.y <= b.hi.y && p.z <= b.hi.z;
}

class ListIndex final : public TopLevelIndex {
public:
    ListIndex(std::span<const InfluenceArea* const> areas, double tolerance)
        : areas_(areas.begin(), areas.end()), tolerance_(tolerance) {}
    std::size_t lookup(const Vec3& p, std::uint32_t* out, LookupStats& stats) const override {
        std::size_t n = 0;
        for (std::uint32_t i = 0; i < areas_.size(); ++i) {
            ++stats.volume_tests;
            if (areas_[i]->contains(p, tolerance_)) out[n++] = i;
        }
        return n;
    }
    [[nodiscard]] IndexStats stats() const override { return {1, 1, areas_.size() * sizeof(void*)}; }
    [[nodiscard]] std::vector<IndexCell> cells() const override {
        return {{union_bounds(areas_, tolerance_), std::uint32_t(areas_.size()), 0}};
    }

private:
    std::vector<const InfluenceArea*> areas_;
    double tolerance_;
};

// The paper's octree: a cell is a leaf when every area contains it or misses it, or at the
// maximum depth; cells and volumes are classified by separating axes.
class OctreeIndex final : public TopLevelIndex {
public:
    OctreeIndex(std::span<const InfluenceArea* const> areas, int max_depth, double tolerance)
        : areas_(areas.begin(), areas.end()), tolerance_(tolerance) {
        std::vector<Entry> all;
        for (std::uint32_t i = 0; i < areas.size(); ++i) all.push_back({i, false});
        root_ = union_bounds(areas, tolerance);
        nodes_.push_back({root_.center(), -1, 0});
        build(0, root_, classify(root_, areas_, all, tolerance_), 0, max_depth);
    }

    std::size_t lookup(const Vec3& p, std::uint32_t* out, LookupStats& stats) const override {
        ++stats.nodes_visited;
        if (!inside_box(root_, p)) return 0;
        std::uint32_t i = 0;
        while (nodes_[i].children >= 0) {
            const Vec3& c = nodes_[i].center;
            i = std::uint32_t(nodes_[i].children) + (p.x > c.x) + 2 * (p.y > c.y) + 4 * (p.z > c.z);
            ++stats.nodes_visited;
        }
        return lists_.answer(nodes_[i].list, areas_, p, tolerance_, out, stats);
    }
    [[nodiscard]] IndexStats stats() const override {
        std::size_t leaves = 0;
        for (const Node& n : nodes_) leaves += n.children < 0;
        return {nodes_.size(), leaves, nodes_.size() * sizeof(Node) + lists_.bytes()};
    }
    [[nodiscard]] std::vector<IndexCell> cells() const override {
        std::vector<IndexCell> out;
        collect(0, root_, out);
        return out;
    }

private:
    // A bound on memory (about 160 MB of nodes): a deep octree around a volume's surface
    // grows by four times a level.
    static constexpr std::size_t kMaxNodes = std::size_t(1) << 23;

    // 20 bytes: a lookup walks only centres, so that more of the tree stays in cache.
    struct Node {
        Vec3 center;            // where the children meet
        std::int32_t children;  // first of 8, or -1 for a leaf
        std::uint32_t list;     // a leaf's entry list
    };

    static Aabb octant(const Aabb& box, const Vec3& c, int k) {
        return {{k & 1 ? c.x : box.lo.x, k & 2 ? c.y : box.lo.y, k & 4 ? c.z : box.lo.z},
                {k & 1 ? box.hi.x : c.x, k & 2 ? box.hi.y : c.y, k & 4 ? box.hi.z : c.z}};
    }

    void collect(std::uint32_t index, const Aabb& box, std::vector<IndexCell>& out) const {
        const Node& n = nodes_[index];
        if (n.children < 0) {
            out.push_back(lists_.cell(n.list, box));
            return;
        }
        for (int k = 0; k < 8; ++k) collect(std::uint32_t(n.children + k), octant(box, n.center, k), out);
    }

    void build(std::uint32_t index, const Aabb& box, std::vector<Entry> entries, int depth, int max_depth) {
        const bool settled = std::all_of(entries.begin(), entries.end(), [](const Entry& e) { return e.certain; });
        if (settled || depth >= max_depth) {
            nodes_[index].list = std::uint32_t(lists_.offset.size() - 1);
            lists_.add(entries);
            return;
        }
        if (nodes_.size() + 8 > kMaxNodes)
            throw ParameterError("top-level index: an octree of max_depth " + std::to_string(max_depth) +
                                        " over these volumes needs more than " + std::to_string(kMaxNodes) +
                                        " nodes; give a smaller max_depth");
        const Vec3 c = nodes_[index].center;
        const auto first = std::int32_t(nodes_.size());
        nodes_[index].children = first;
        std::array<Aabb, 8> children;
        for (int k = 0; k < 8; ++k) {
            children[k] = octant(box, c, k);
            nodes_.push_back({children[k].center(), -1, 0});
        }
        for (int k = 0; k < 8; ++k)
            build(std::uint32_t(first + k), children[k], classify(children[k], areas_, entries, tolerance_), depth + 1,
                  max_depth);
    }

    std::vector<const InfluenceArea*> areas_;
    double tolerance_;
    Aabb root_;
    std::vector<Node> nodes_;
    EntryLists lists_;
};

// Uniform cells over the volumes' bounds.
class GridIndex final : public TopLevelIndex {
public:
    GridIndex(std::span<const InfluenceArea* const> areas, int resolution, double tolerance)
        : areas_(areas.begin(), areas.end()), tolerance_(tolerance), box_(union_bounds(areas, tolerance)), n_(resolution) {
        std::vector<Entry> all;
        for (std::uint32_t i = 0; i < areas.size(); ++i) all.push_back({i, false});
        for (int z = 0; z < n_; ++z)
            for (int y = 0; y < n_; ++y)
                for (int x = 0; x < n_; ++x) {
                    // Cells are widened by a hair so that a point on a shared face is listed by both.
                    Aabb wide = cell_box(x, y, z);
                    const Vec3 pad = box_.extent() * 1e-6f;
                    wide.lo = wide.lo - pad;
                    wide.hi = wide.hi + pad;
                    lists_.add(classify(wide, areas_, all, tolerance_));
                }
    }

    std::size_t lookup(const Vec3& p, std::uint32_t* out, LookupStats& stats) const override {
        ++stats.nodes_visited;
        if (!inside_box(box_, p)) return 0;
        const Vec3 e = box_.extent();
        auto cell = [&](int k) {
            const float t = e[k] > 0 ? (p[k] - box_.lo[k]) / e[k] : 0.0f;
            return std::clamp(int(t * float(n_)), 0, n_ - 1);
        };
        return lists_.answer(std::size_t((cell(2) * n_ + cell(1)) * n_ + cell(0)), areas_, p, tolerance_, out, stats);
    }
    [[nodiscard]] IndexStats stats() const override {
        const std::size_t cells = std::size_t(n_) * n_ * n_;
        return {cells, cells, lists_.bytes()};
    }
    [[nodiscard]] std::vector<IndexCell> cells() const override {
        std::vector<IndexCell> out;
        for (int z = 0; z < n_; ++z)
            for (int y = 0; y < n_; ++y)
                for (int x = 0; x < n_; ++x)
                    out.push_back(lists_.cell(std::size_t((z * n_ + y) * n_ + x), cell_box(x, y, z)));
        return out;
    }

private:
    [[nodiscard]] Aabb cell_box(int x, int y, int z) const {
        const Vec3 e = box_.extent();
        return {box_.lo + Vec3{e.x * x / n_, e.y * y / n_, e.z * z / n_},
                box_.lo + Vec3{e.x * (x + 1) / n_, e.y * (y + 1) / n_, e.z * (z + 1) / n_}};
    }

    std::vector<const InfluenceArea*> areas_;
    double tolerance_;
    Aabb box_;
    int n_;
    EntryLists lists_;
};

// A BSP over the volumes' own face planes: each node splits by the plane that best divides
// its candidate areas; an area that straddles a plane goes to both sides. Leaves test their
// candidates.
class BspIndex final : public TopLevelIndex {
public:
    BspIndex(std::span<const InfluenceArea* const> areas, int max_depth, double tolerance)
        : areas_(areas.begin(), areas.end()), tolerance_(tolerance) {
        std::vector<std::uint32_t> all(areas.size());
        for (std::uint32_t i = 0; i < all.size(); ++i) all[i] = i;
        build(all, 0, max_depth);
    }

    std::size_t lookup(const Vec3& p, std::uint32_t* out, LookupStats& stats) const override {
        std::uint32_t i = 0;
        ++stats.nodes_visited;
        while (nodes_[i].left >= 0) {
            const HalfSpace& h = nodes_[i].plane;
            const double s = h.normal.x * p.x + h.normal.y * p.y + h.normal.z * p.z - h.offset;
            i = std::uint32_t(s <= 0 ? nodes_[i].left : nodes_[i].right);
            ++stats.nodes_visited;
        }
        return lists_.answer(nodes_[i].list, areas_, p, tolerance_, out, stats);
    }
    [[nodiscard]] IndexStats stats() const override {
        std::size_t leaves = 0;
        for (const Node& n : nodes_) leaves += n.left < 0;
        return {nodes_.size(), leaves, nodes_.size() * sizeof(Node) + lists_.bytes()};
    }
    [[nodiscard]] std::vector<IndexCell> cells() const override {
        const Aabb root = union_bounds(areas_, tolerance_);
        std::vector<HalfSpace> region;
        for (int k = 0; k < 3; ++k) {
            const double e[3] = {double(k == 0), double(k == 1), double(k == 2)};
            region.push_back({{e[0], e[1], e[2]}, root.hi[k]});
            region.push_back({{-e[0], -e[1], -e[2]}, -double(root.lo[k])});
        }
        std::vector<IndexCell> out;
        collect(0, region, out);
        return out;
    }

private:
    struct Node {
        HalfSpace plane;
        std::int32_t left = -1, right = -1;
        std::uint32_t list = 0;
    };

    // The bounding box of the convex region {p : n . p <= d for each half-space}: its vertices
    // are where three of the planes meet (a region has at most a few dozen planes).
    static Aabb region_bounds(const std::vector<HalfSpace>& region) {
        using V = std::array<double, 3>;
        auto vec = [](const DVec3& d) { return V{d.x, d.y, d.z}; };
        auto cross = [](const V& a, const V& b) {
            return V{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
        };
        auto dot = [](const V& a, const V& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; };
        Aabb box;
        const std::size_t n = region.size();
        for (std::size_t a = 0; a < n; ++a)
            for (std::size_t b = a + 1; b < n; ++b)
                for (std::size_t c = b + 1; c < n; ++c) {
                    const V na = vec(region[a].normal), nb = vec(region[b].normal), nc = vec(region[c].normal);
                    const V bc = cross(nb, nc), ca = cross(nc, na), ab = cross(na, nb);
                    const double det = dot(na, bc);
                    if (std::fabs(det) < 1e-12) continue;
                    V p;
                    for (int k = 0; k < 3; ++k)
                        p[k] = (bc[k] * region[a].offset + ca[k] * region[b].offset + ab[k] * region[c].offset) / det;
                    const double eps = 1e-9 * (std::fabs(p[0]) + std::fabs(p[1]) + std::fabs(p[2]) + 1);
                    if (std::all_of(region.begin(), region.end(),
                                    [&](const HalfSpace& h) { return dot(vec(h.normal), p) <= h.offset + eps; }))
                        box.extend(Vec3{float(p[0]), float(p[1]), float(p[2])});
                }
        return box;
    }

    void collect(std::uint32_t index, std::vector<HalfSpace>& region, std::vector<IndexCell>& out) const {
        const Node& node = nodes_[index];
        if (node.left < 0) {
            out.push_back(lists_.cell(node.list, region_bounds(region)));
            return;
        }
        region.push_back(node.plane);
        collect(std::uint32_t(node.left), region, out);
        const DVec3& m = node.plane.normal;
        region.back() = {{-m.x, -m.y, -m.z}, -node.plane.offset};
        collect(std::uint32_t(node.right), region, out);
        region.pop_back();
    }

    // -1: the volume (grown by the tolerance) lies on the plane's inner side, +1: the outer
    // side, 0: it reaches both, as a volume with a face on the plane does.
    int side(const InfluenceArea& a, const HalfSpace& h) const {
        double lo = kInf, hi = -kInf;
        for (const DVec3& c : a.corners()) {
            const double s = h.normal.x * c.x + h.normal.y * c.y + h.normal.z * c.z - h.offset;
            lo = std::min(lo, s);
            hi = std::max(hi, s);
        }
        const double reach = 3 * tolerance_ + 1e-9 * (std::fabs(h.offset) + 1);
        const bool inner = lo <= reach, outer = hi >= -reach;
        return inner && outer ? 0 : (outer ? 1 : -1);
    }

    std::uint32_t build(const std::vector<std::uint32_t>& candidates, int depth, int max_depth) {
        const auto index = std::uint32_t(nodes_.size());
        nodes_.push_back({});
        std::vector<std::uint32_t> best_left, best_right;
        HalfSpace best_plane{};
        std::size_t best_score = candidates.size() * 2;
        if (depth < max_depth && candidates.size() > 1)
            for (const std::uint32_t c : candidates)
                for (const HalfSpace& h : areas_[c]->planes()) {
                    std::vector<std::uint32_t> l, r;
                    for (const std::uint32_t d : candidates) {
                        const int s = side(*areas_[d], h);
                        if (s <= 0) l.push_back(d);
                        if (s >= 0) r.push_back(d);
                    }
                    const std::size_t score = std::max(l.size(), r.size()) + (l.size() + r.size() - candidates.size());
                    if (l.size() < candidates.size() && r.size() < candidates.size() && score < best_score) {
                        best_score = score;
                        best_plane = h;
                        best_left = std::move(l);
                        best_right = std::move(r);
                    }
                }
        if (best_left.empty() && best_right.empty()) {
            std::vector<Entry> entries;
            for (const std::uint32_t c : candidates) entries.push_back({c, false});
            nodes_[index].list = std::uint32_t(lists_.offset.size() - 1);
            lists_.add(entries);
            return index;
        }
        nodes_[index].plane = best_plane;
        const std::uint32_t left = build(best_left, depth + 1, max_depth);
        const std::uint32_t right = build(best_right, depth + 1, max_depth);
        nodes_[index].left = std::int32_t(left);
        nodes_[index].right = std::int32_t(right);
        return index;
    }

    std::vector<const InfluenceArea*> areas_;
    double tolerance_;
    std::vector<Node> nodes_;
    EntryLists lists_;
};

}  // namespace

IndexKind parse_index_kind(const std::string& name) {
    return parse_name<IndexKind>(kIndexKindNames, name, "top-level index");
}

std::unique_ptr<TopLevelIndex> make_index(IndexKind kind, std::span<const InfluenceArea* const> areas,
                                          const IndexParams& params) {
    if (params.max_depth < 0 || params.max_depth > IndexParams::kMaxDepth)
        throw ParameterError("top-level parameter 'max_depth' must be in [0, " + std::to_string(IndexParams::kMaxDepth) +
                             "], got " + std::to_string(params.max_depth));
    if (params.resolution < 1 || params.resolution > IndexParams::kMaxResolution)
        throw ParameterError("top-level parameter 'resolution' must be in [1, " +
                             std::to_string(IndexParams::kMaxResolution) + "], got " + std::to_string(params.resolution));
    switch (kind) {
        case IndexKind::list: return std::make_unique<ListIndex>(areas, params.tolerance);
        case IndexKind::octree: return std::make_unique<OctreeIndex>(areas, params.max_depth, params.tolerance);
        case IndexKind::grid: return std::make_unique<GridIndex>(areas, params.resolution, params.tolerance);
        case IndexKind::kdtree: return std::make_unique<BspIndex>(areas, params.max_depth, params.tolerance);
    }
    return nullptr;
}

}  // namespace bvhlab
