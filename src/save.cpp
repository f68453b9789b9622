// What a saved tree and a saved scene hold (the file around it is archive.h's), and the checks
// that a loaded one can be traced without leaving its arrays.
#include <cstring>
#include <string>
#include <vector>

#include "bvhlab/errors.h"
#include "bvhlab/scene.h"
#include "bvhlab/triangle_bvh.h"

namespace bvhlab {
namespace {

// The deepest tree a load accepts: the builder's own limit (BuildParams::validate).
constexpr int kMaxLoadedDepth = kTraversalStackSize - 8;

template <int N>
void save_wide(ArchiveWriter& out, const WideBvh<N>& wide) {
    out.array(wide.nodes);
    out.value(wide.root);
}

template <int N>
void load_wide(ArchiveReader& in, WideBvh<N>& wide) {
    in.array(wide.nodes, "wide nodes");
    wide.root = in.value<Node>("wide root");
}

// Children after their parent (the layouts are depth-first), in a pair of their own that starts
// an even slot past the padding, and every node the child of one parent, so that a walk
// neither loops, revisits nor reaches the padding; leaves inside the primitive range.
void check_binary(const ArchiveReader& in, const Bvh& bvh) {
    if (bvh.nodes.size() == 1) in.fail("a binary tree of one slot (a root needs its padding slot)");
    std::vector<char> parented(bvh.nodes.size());
    for (std::size_t i = 0; i < bvh.nodes.size(); ++i) {
        if (i == 1) continue;
        const Node& n = bvh.nodes[i];
        const bool fits = n.is_leaf() ? std::uint64_t(n.first) + n.count <= bvh.prim_ids.size()
                                      : n.first > i && n.first >= 2 && n.first % 2 == 0 &&
                                            std::uint64_t(n.first) + 1 < bvh.nodes.size() && !parented[n.first] &&
                                            !parented[n.first + 1];
        if (!fits) in.fail("binary node " + std::to_string(i) + " points outside the tree");
        if (!n.is_leaf()) parented[n.first] = parented[n.first + 1] = 1;
    }
    if (!bvh.empty() && bvh.depth() > kMaxLoadedDepth)
        in.fail("a binary tree " + std::to_string(bvh.depth()) + " levels deep (at most " +
                std::to_string(kMaxLoadedDepth) + ")");
}

template <int N>
void check_wide(const ArchiveReader& in, const WideBvh<N>& wide, std::size_t packets) {
    std::vector<char> parented(wide.nodes.size());
    for (std::size_t i = 0; i < wide.nodes.size(); ++i) {
        const WideNode<N>& n = wide.nodes[i];
        bool empty_seen = false;
        for (int c = 0; c < N; ++c) {
            bool fits;
            if (n.first[c] == kEmptySlot) {
                fits = true;
                empty_seen = true;
            } else if (empty_seen) {
                fits = false;  // children fill the slots from the front
            } else if (n.count[c] == 0) {
                fits = n.first[c] > i && n.first[c] < wide.nodes.size() && !parented[n.first[c]];
                if (fits) parented[n.first[c]] = 1;
            } else {
                fits = std::uint64_t(n.first[c]) + (std::uint64_t(n.count[c]) + TrianglePacket::kLanes - 1) /
                                                       TrianglePacket::kLanes <= packets;
            }
            if (!fits) in.fail(std::to_string(N) + "-wide node " + std::to_string(i) + " points outside the tree");
        }
    }
    if (!wide.empty() && wide.depth() > kMaxLoadedDepth)
        in.fail("a wide tree " + std::to_string(wide.depth()) + " levels deep");
}

}  // namespace

void TriangleBvh::save(ArchiveWriter& out) const {
    out.reserve(memory_bytes() + 256);
    out.value(std::int32_t(width_));
    out.value(std::uint64_t(triangle_count_));
    out.array(bvh_.nodes);
    out.array(bvh_.prim_ids);
    save_wide(out, wide4_);
    save_wide(out, wide8_);
    out.array(tris_);
    out.array(packets_);
    out.value(timings_);
}

TriangleBvh TriangleBvh::load(ArchiveReader& in) {
    TriangleBvh b;
    b.width_ = in.value<std::int32_t>("width");
    if (b.width_ != 2 && b.width_ != 4 && b.width_ != 8) in.fail("width " + std::to_string(b.width_));
    b.triangle_count_ = in.value<std::uint64_t>("triangle count");
    in.array(b.bvh_.nodes, "binary nodes");
    in.array(b.bvh_.prim_ids, "primitive indices");
    load_wide(in, b.wide4_);
    load_wide(in, b.wide8_);
    in.array(b.tris_, "triangles");
    in.array(b.packets_, "triangle packets");
    b.timings_ = in.value<BuildTimings>("build timings");
    b.check_structure(in);
    b.mark_shared();
    return b;
}

void TriangleBvh::check_structure(const ArchiveReader& in) const {
    if (bvh_.prim_ids.size() < triangle_count_) in.fail("fewer primitive indices than triangles");
    check_binary(in, bvh_);
    if (width_ == 2 && tris_.size() != bvh_.prim_ids.size()) in.fail("the triangles do not match the primitive indices");
    if (width_ == 4 && (wide4_.empty() != bvh_.empty() || !wide8_.empty()))
        in.fail("a width-4 tree without its 4-wide nodes");
    if (width_ == 8 && (wide8_.empty() != bvh_.empty() || !wide4_.empty()))
        in.fail("a width-8 tree without its 8-wide nodes");
    check_wide(in, wide4_, packets_.size());
    check_wide(in, wide8_, packets_.size());
}

std::string TriangleBvh::save() const {
    ArchiveWriter out(ArchiveKind::triangle_bvh);
    save(out);
    return out.finish();
}

TriangleBvh TriangleBvh::load(std::string_view file, const std::string& source) {
    ArchiveReader in(file, ArchiveKind::triangle_bvh, source);
    TriangleBvh b = load(in);
    in.finish();
    return b;
}

void Scene::save(ArchiveWriter& out) const {
    out.value(std::uint64_t(areas_.size()));
    for (const InfluenceArea* a : areas_) out.value(a->planes());
    out.value(std::uint8_t(unsigned(params_.compat_paper) | unsigned(params_.paper_octree) << 1));
    out.value(params_.affinity_deg);
    out.value(std::uint32_t(params_.index));
    out.value(std::int32_t(params_.index_params.max_depth));
    out.value(std::int32_t(params_.index_params.resolution));
    out.value(cos_tolerance_);
    out.value(scale_);
    out.value(tolerance_);
    out.array(holds_all_);
    for (const auto& local : locals_) {
        out.value(std::uint8_t(local != nullptr));
        if (local) local->save(out);
    }
    global_->save(out);
}

std::unique_ptr<Scene> Scene::load(ArchiveReader& in, std::span<const InfluenceArea* const> areas,
                                   RaySpaceTrees ray_space) {
    std::unique_ptr<Scene> s(new Scene);
    s->params_.ray_space = ray_space;
    const auto count = in.value<std::uint64_t>("area count");
    if (count != areas.size())
        throw AreaError("the saved scene has " + std::to_string(count) + " area(s), " +
                           std::to_string(areas.size()) + " given");
    for (std::size_t i = 0; i < count; ++i) {
        const auto planes = in.value<std::array<HalfSpace, 6>>("area planes");
        if (std::memcmp(&planes, &areas[i]->planes(), sizeof(planes)) != 0)
            throw AreaError("area " + std::to_string(i) + " is not the one the scene was saved with");
    }
    s->areas_.assign(areas.begin(), areas.end());
    const auto compat = in.value<std::uint8_t>("compat");
    if (compat > 3) in.fail("compatibility flags " + std::to_string(compat));
    s->params_.compat_paper = (compat & 1) != 0;
    s->params_.paper_octree = (compat & 2) != 0;
    s->params_.affinity_deg = in.value<double>("affinity");
    const auto index = in.value<std::uint32_t>("index kind");
    if (index > std::uint32_t(IndexKind::kdtree)) in.fail("index kind " + std::to_string(index));
    s->params_.index = IndexKind(index);
    s->params_.index_params.max_depth = in.value<std::int32_t>("index depth");
    s->params_.index_params.resolution = in.value<std::int32_t>("index resolution");
    if (s->params_.index_params.max_depth < 0 || s->params_.index_params.max_depth > IndexParams::kMaxDepth ||
        s->params_.index_params.resolution < 1 || s->params_.index_params.resolution > IndexParams::kMaxResolution)
        in.fail("index parameters out of range");
    if (s->params_.paper_octree)
        s->paper_octree_ = std::make_unique<PaperOctree>(s->areas_, s->params_.index_params.max_depth);
    s->cos_tolerance_ = in.value<double>("affinity cosine");
    s->scale_ = in.value<double>("scale");
    s->tolerance_ = in.value<double>("tolerance");
    in.array(s->holds_all_, "volume flags", count);
    if (s->holds_all_.size() != count) in.fail("volume flags do not match the areas");
    for (std::size_t i = 0; i < count; ++i)
        s->locals_.push_back(in.value<std::uint8_t>("local flag") ? std::make_unique<TriangleBvh>(TriangleBvh::load(in))
                                                                  : nullptr);
    s->global_ = std::make_unique<TriangleBvh>(TriangleBvh::load(in));
    s->type_areas();  // after the affinity, which it reads
    s->survey_trees();
    s->make_space_trees(0);
    IndexParams index_params = s->params_.index_params;
    index_params.tolerance = s->tolerance_;
    s->index_ = make_index(s->params_.index, s->areas_, index_params);
    return s;
}

std::string Scene::save() const {
    ArchiveWriter out(ArchiveKind::scene);
    save(out);
    return out.finish();
}

std::unique_ptr<Scene> Scene::load(std::string_view file, std::span<const InfluenceArea* const> areas,
                                   const std::string& source, RaySpaceTrees ray_space) {
    ArchiveReader in(file, ArchiveKind::scene, source);
    std::unique_ptr<Scene> s = load(in, areas, ray_space);
    in.finish();
    return s;
}

}  // namespace bvhlab
