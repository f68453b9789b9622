// The original program's top-level octree (paper.h): voxels that stand for the areas' volumes,
// for choosing each local BVH's triangles and each ray's BVH as the original did.
#include <algorithm>

#include "bvhlab/paper.h"

namespace bvhlab {

PaperOctree::PaperOctree(std::span<const InfluenceArea* const> areas, int max_depth)
    : areas_(areas.begin(), areas.end()) {
    if (max_depth < 0 || max_depth > 10)
        throw ParameterError("paper octree: max_depth must be in [0, 10], got " + std::to_string(max_depth));
    Aabb root;
    std::vector<std::uint32_t> all;
    for (std::uint32_t i = 0; i < areas_.size(); ++i) {
        root.extend(areas_[i]->bounds());
        all.push_back(i);
    }
    nodes_.push_back({root, -1, 0});
    build(0, all, {}, 0, max_depth);
}

void PaperOctree::build(std::uint32_t index, const std::vector<std::uint32_t>& meeting,
                        const std::vector<std::uint32_t>& inside, int depth, int max_depth) {
    const Aabb box = nodes_[index].box;
    std::vector<std::uint32_t> contained = inside, straddling;
    for (const std::uint32_t a : meeting) {
        const InfluenceArea& area = *areas_[a];
        if (!area.meets(box)) continue;
        const bool frustum = dynamic_cast<const PointArea*>(&area) != nullptr;
        if (!frustum && area.place(box) == InfluenceArea::Placement::inside)
            contained.push_back(a);
        else
            straddling.push_back(a);
    }
    if (straddling.empty() || depth >= max_depth) {
        contained.insert(contained.end(), straddling.begin(), straddling.end());
        std::sort(contained.begin(), contained.end());
        nodes_[index].list = std::uint32_t(offsets_.size() - 1);
        entries_.insert(entries_.end(), contained.begin(), contained.end());
        offsets_.push_back(std::uint32_t(entries_.size()));
        return;
    }
    const auto first = std::int32_t(nodes_.size());
    nodes_[index].children = first;
    const Vec3 half = box.extent() * 0.5f;
    for (int i = 0; i < 8; ++i) {
        const Vec3 pos{float(i & 1), float(i >> 1 & 1), float(i >> 2 & 1)};
        nodes_.push_back({{box.lo + half * pos, box.hi - half * (Vec3{1, 1, 1} - pos)}, -1, 0});
    }
    for (int i = 0; i < 8; ++i) build(std::uint32_t(first + i), straddling, contained, depth + 1, max_depth);
}

std::span<const std::uint32_t> PaperOctree::lookup(const Vec3& p) const {
    constexpr float tol = 0.01f;
    const Aabb& r = nodes_[0].box;
    if (!(p.x >= r.lo.x - tol && p.y >= r.lo.y - tol && p.z >= r.lo.z - tol && p.x <= r.hi.x + tol &&
          p.y <= r.hi.y + tol && p.z <= r.hi.z + tol))
        return {};
    std::uint32_t i = 0;
    while (nodes_[i].children >= 0) {
        const Vec3 c = nodes_[i].box.center();
        i = std::uint32_t(nodes_[i].children) + (p.x > c.x) + 2 * (p.y > c.y) + 4 * (p.z > c.z);
    }
    const std::uint32_t l = nodes_[i].list;
    return {entries_.data() + offsets_[l], entries_.data() + offsets_[l + 1]};
}

std::vector<std::uint32_t> PaperOctree::select(const Mesh& mesh, std::uint32_t area) const {
    std::vector<char> in(mesh.vertices.size());
    for (std::size_t v = 0; v < mesh.vertices.size(); ++v) {
        const auto list = lookup(mesh.vertices[v]);
        in[v] = std::binary_search(list.begin(), list.end(), area);
    }
    std::vector<std::uint32_t> faces;
    for (std::size_t f = 0; f < mesh.faces.size(); ++f) {
        const Face& face = mesh.faces[f];
        if (in[face[0]] || in[face[1]] || in[face[2]]) faces.push_back(std::uint32_t(f));
    }
    return faces;
}

}  // namespace bvhlab
