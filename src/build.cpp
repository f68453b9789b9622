#include "bvhlab/build.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/parallel_invoke.h>
#include <tbb/parallel_reduce.h>

#include <algorithm>
#include <array>
#include <limits>
#include <chrono>
#include <memory>
#include <utility>
#include <stdexcept>
#include <vector>

#include "parallel.h"
#include "simd.h"
#include "bvhlab/reinsert.h"
#include "bvhlab/traverse.h"

namespace bvhlab {
namespace {

constexpr std::size_t kBinningGrain = 8192;
constexpr int kMaxBins = 256;

// A primitive as the builder moves it: its box, with its index in the spare lane of `lo`
// (never used in arithmetic). Partitioning moves these 32 bytes, so binning reads memory in
// order. The split key is lo + hi, twice the box centre.
struct PrimRef {
    Box4 box;
    [[nodiscard]] std::uint32_t id() const { return lane_bits(box.lo, 3); }
    [[nodiscard]] V4 key() const { return xyz(box.lo) + box.hi; }
};

struct Bin {
    Box4 box;
    std::uint32_t count = 0;
};

// Bins of all three axes. Merging is exact (min, max, integer sums), so a parallel reduction
// gives the same bins as a sequential pass whatever the split of the work.
struct Binning {
    int n = 0;
    std::array<Bin, 3 * kMaxBins> bins;
    void reset(int count) {
        n = count;
        for (int i = 0; i < 3 * n; ++i) bins[i] = Bin{};
    }
    void merge(const Binning& other) {
        for (int i = 0; i < 3 * n; ++i) {
            bins[i].box.extend(other.bins[i].box);
            bins[i].count += other.bins[i].count;
        }
    }
};

// Maps a centre to its bin on each axis, relative to the node's centroid bounds.
struct BinMap {
    V4 origin, scale;
    int last;
    BinMap(const Box4& centroids, int bins) : origin(centroids.lo), last(bins - 1) {
        const V4 e = centroids.hi - centroids.lo;
        for (int k = 0; k < 3; ++k) scale[k] = e[k] > 0.0f ? float(bins) * (1.0f - 1e-6f) / e[k] : 0.0f;
        scale[3] = 0.0f;
    }
    // All three axes at once; the key's spare lane is masked off before any arithmetic.
    [[nodiscard]] I4 operator()(const V4& c) const {
        const I4 b = __builtin_convertvector((xyz(c) - origin) * scale, I4);
        return b < 0 ? I4{} : (b > last ? I4{} + last : b);
    }
    [[nodiscard]] int operator()(const V4& c, int axis) const {
        return std::clamp(int((c[axis] - origin[axis]) * scale[axis]), 0, last);
    }
};

// Bins per axis for a node of n primitives: fewer for small nodes, whose sweeps would
// otherwise cost more than their binning.
int bins_for(std::uint32_t n, int bins) { return std::clamp(int(n) / 4, std::min(bins, 4), bins); }

// Temporary node. The children of an interior node whose primitives split at index m live at
// 2m and 2m + 1: split indices are unique, so parallel subtrees never collide and the tree
// does not depend on the order in which tasks ran.
// Trivially constructible: the 2n slots are allocated uninitialised, and only reached ones written.
struct TmpNode {
    V4 lo, hi;
    std::uint32_t begin, end, split;  // split == 0: leaf
};

// A candidate split: plane `bin` on `axis`, with cost C_tri (P_L n_L + P_R n_R).
struct Candidate {
    int axis = -1, bin = -1;
    double cost = kInf, p_left = 0, p_right = 0;
    [[nodiscard]] bool valid() const { return axis >= 0; }
};

struct NodeRecord {
    SplitStrategy strategy = SplitStrategy::leaf;
    int orientations_tried = 0;
    Candidate split;
    double p_father = -1;  // < 0: not computed
    double seconds = 0;
};

Aabb aabb(const Box4& b) { return {{b.lo[0], b.lo[1], b.lo[2]}, {b.hi[0], b.hi[1], b.hi[2]}}; }

// P(box) of SAH: SA(box) / SA(root).
struct SahProbability {
    double inv_root_area;
    double operator()(const Box4& b) const { return b.half_area() * inv_root_area; }
};

// P(box) of PAH: the area's exact hit probability, blended with SAH's when regularised.
struct AreaProbability {
    const InfluenceArea* area;
    double sah_weight;
    SahProbability sah;
    double operator()(const Box4& b) const {
        const double p = area->probability(aabb(b));
        return sah_weight > 0 ? (1 - sah_weight) * p + sah_weight * sah(b) : p;
    }
};

// P(box) of a heuristic given as a function (Heuristic::custom), asked in batches by sweeps.
struct FunctionProbability {
    const BoxProbabilityFunction* function;
    double operator()(const Box4& b) const {
        const Aabb box = aabb(b);
        double p = 0;
        (*function)({&box, 1}, {&p, 1});
        return p;
    }
    void batch(std::span<const Aabb> boxes, std::span<double> out) const { (*function)(boxes, out); }
};

// A box for scratch arrays: no initialisation (a sweep fills only the entries it uses).
struct BoxCorners {
    V4 lo, hi;
};

// P of many boxes: in one call where the probability takes batches, else one by one.
template <class P>
void probabilities(const P& probability, std::span<const BoxCorners> boxes, std::span<double> out) {
    if constexpr (requires { probability.batch(std::span<const Aabb>{}, out); }) {
        std::vector<Aabb> plain(boxes.size());
        for (std::size_t i = 0; i < boxes.size(); ++i) plain[i] = aabb(Box4(boxes[i].lo, boxes[i].hi));
        probability.batch(plain, out);
    } else {
        for (std::size_t i = 0; i < boxes.size(); ++i) out[i] = probability(Box4(boxes[i].lo, boxes[i].hi));
    }
}

class Clock {
public:
#ifdef BVHLAB_NODE_TIMINGS
    Clock() : start_(std::chrono::steady_clock::now()) {}
    [[nodiscard]] double seconds() const {
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    }

private:
    std::chrono::steady_clock::time_point start_;
#else
    [[nodiscard]] double seconds() const { return 0; }  // per-node timings are compiled out
#endif
};

template <class Probability>
class Builder {
public:
    Builder(std::span<const Aabb> boxes, const BuildParams& params, const InfluenceArea* area, Probability probability,
            bool record)
        : params_(params), area_(area), probability_(probability), refs_(boxes.size()),
          tmp_(std::make_unique_for_overwrite<TmpNode[]>(2 * boxes.size())) {
        if (record) records_.resize(2 * boxes.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, boxes.size(), kBinningGrain), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                refs_[i].box = Box4(boxes[i]);
                set_lane_bits(refs_[i].box.lo, 3, std::uint32_t(i));
            }
        });
    }

    Bvh run(const Box4& box, const Box4& centroids, BuildObserver* observer) {
        Bvh bvh;
        build(0, 0, std::uint32_t(refs_.size()), box, centroids, 0);
        flatten(bvh, observer);
        bvh.prim_ids.resize(refs_.size());
        for (std::size_t i = 0; i < refs_.size(); ++i) bvh.prim_ids[i] = refs_[i].id();
        if (observer) observer->on_finish(bvh);
        return bvh;
    }

private:
    struct Choice {
        Candidate split;
        SplitStrategy strategy = SplitStrategy::heuristic;
        int tried = 0;
    };

    void build(std::uint32_t index, std::uint32_t begin, std::uint32_t end, const Box4& box, const Box4& centroids,
               int depth) {
        const Clock clock;
        TmpNode& node = tmp_[index];
        node.lo = box.lo;
        node.hi = box.hi;
        node.begin = begin;
        node.end = end;
        node.split = 0;
        const std::uint32_t n = end - begin;
        if (n <= std::uint32_t(params_.max_triangles_per_leaf) || depth >= params_.max_levels) return;

        const double p_father = probability_(box);
        if (!records_.empty()) records_[index].p_father = p_father;
        const CostConstants& costs = params_.costs;
        const double c_tri = costs.c_tri;
        if ((params_.max_leaf_cost > 0 && costs.leaf(n, p_father) <= params_.max_leaf_cost) ||
            (params_.max_leaf_area > 0 && 2 * box.half_area() <= params_.max_leaf_area) ||
            (params_.max_leaf_hit_probability > 0 && p_father <= params_.max_leaf_hit_probability))
            return;

        const bool fits = n <= std::uint32_t(params_.max_leaf_size);
        const V4 spread = centroids.hi - centroids.lo;
        std::uint32_t mid = 0;
        Box4 left_box, right_box, left_c, right_c;
        Choice choice;
        if (spread[0] > 0.0f || spread[1] > 0.0f || spread[2] > 0.0f) {
            const int nb = bins_for(n, params_.bins);
            const BinMap map(centroids, nb);
            thread_local Binning scratch;
            std::unique_ptr<Binning> large;
            const Binning& binning = bin(begin, end, map, scratch, large);
            choice = choose(binning, n, box, spread, p_father, depth);
            if (choice.split.valid()) {
                const double split_cost = costs.interior(2, p_father) + choice.split.cost;
                if (!params_.always_split && fits && costs.leaf(n, p_father) <= split_cost) return;
                const Bin* bins = &binning.bins[std::size_t(choice.split.axis) * nb];
                for (int b = 0; b < nb; ++b) (b <= choice.split.bin ? left_box : right_box).extend(bins[b].box);
                mid = partition(begin, end, map, choice.split, left_c, right_c);
            }
        }
        if (mid == 0) {  // the centroids cannot be told apart
            if (fits) return;
            choice = {};
            choice.strategy = SplitStrategy::median;
            mid = median_split(begin, end, centroids, left_box, right_box, left_c, right_c);
        }
        node.split = mid;
        if (!records_.empty()) {
            NodeRecord& r = records_[index];
            r.strategy = choice.strategy;
            r.orientations_tried = choice.tried;
            r.split = choice.split;
            if (choice.strategy == SplitStrategy::median) {
                r.split.p_left = probability_(left_box);
                r.split.p_right = probability_(right_box);
                r.split.cost = c_tri * (r.split.p_left * (mid - begin) + r.split.p_right * (end - mid));
            }
            r.seconds = clock.seconds();
        }

        auto left = [&] { build(2 * mid, begin, mid, left_box, left_c, depth + 1); };
        auto right = [&] { build(2 * mid + 1, mid, end, right_box, right_c, depth + 1); };
        if (n >= params_.parallel_threshold) {
            tbb::parallel_invoke(left, right);
        } else {
            left();
            right();
        }
    }

    // Bins of all three axes. Small nodes are the many: they use one thread's scratch. (A
    // thread waiting in parallel_reduce may run another node's task, so a large node's bins
    // are its own.)
    const Binning& bin(std::uint32_t begin, std::uint32_t end, const BinMap& map, Binning& scratch,
                       std::unique_ptr<Binning>& large) const {
        const int nb = map.last + 1;
        if (end - begin < params_.parallel_threshold) {
            scratch.reset(nb);
            bin_range(scratch, map, begin, end);
            return scratch;
        }
        auto identity = std::make_unique<Binning>();
        identity->reset(nb);
        large = std::make_unique<Binning>(tbb::parallel_reduce(
            tbb::blocked_range<std::uint32_t>(begin, end, kBinningGrain), *identity,
            [&](const tbb::blocked_range<std::uint32_t>& r, Binning acc) {
                bin_range(acc, map, r.begin(), r.end());
                return acc;
            },
            [](Binning a, const Binning& b) {
                a.merge(b);
                return a;
            }));
        return *large;
    }

    void bin_range(Binning& binning, const BinMap& map, std::uint32_t begin, std::uint32_t end) const {
        const int nb = binning.n;
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& r = refs_[i];
            const I4 b = map(r.key());
            for (int k = 0; k < 3; ++k) {
                Bin& bin = binning.bins[k * nb + b[k]];
                bin.box.extend(r.box);
                ++bin.count;
            }
        }
    }

    // The cheapest plane on one axis under P. An empty bin adds a plane that splits exactly
    // as its neighbour does, so it is passed over (and P, dear under PAH, is not evaluated).
    template <class P>
    Candidate sweep(const Binning& binning, int axis, std::uint32_t n, const P& probability) const {
        const int nb = binning.n;
        const Bin* bins = &binning.bins[std::size_t(axis) * nb];
        // The children of each plane b (between bins b and b + 1): what lies right of it, then
        // the planes worth weighing (a plane after an empty bin repeats the one before it; one
        // with everything on the left splits nothing) with both children's boxes.
        std::array<BoxCorners, kMaxBins> right;
        std::array<std::uint32_t, kMaxBins> right_n;
        Box4 acc;
        std::uint32_t count = 0;
        for (int b = nb - 1; b > 0; --b) {
            count += bins[b].count;
            acc.extend(bins[b].box);
            right[b] = {acc.lo, acc.hi};
            right_n[b] = count;
        }
        std::array<BoxCorners, 2 * kMaxBins> children;  // left, right of each plane weighed
        std::array<int, kMaxBins> planes;
        std::array<std::uint32_t, kMaxBins> left_n;
        int weighed = 0;
        acc = Box4{};
        count = 0;
        for (int b = 0; b < nb - 1; ++b) {
            if (bins[b].count == 0) continue;
            acc.extend(bins[b].box);
            count += bins[b].count;
            if (count == n) break;
            planes[weighed] = b;
            left_n[weighed] = count;
            children[2 * weighed] = {acc.lo, acc.hi};
            children[2 * weighed + 1] = right[b + 1];
            ++weighed;
        }
        std::array<double, 2 * kMaxBins> p;
        probabilities(probability, std::span<const BoxCorners>(children.data(), 2 * weighed),
                      std::span<double>(p.data(), 2 * weighed));
        Candidate best;
        const double c_tri = params_.costs.c_tri;
        for (int i = 0; i < weighed; ++i) {
            const int b = planes[i];
            const double cost = c_tri * (p[2 * i] * left_n[i] + p[2 * i + 1] * right_n[b + 1]);
            if (cost < best.cost) best = {axis, b, cost, p[2 * i], p[2 * i + 1]};
        }
        return best;
    }

    // The orientation loop of SPFH and LSPH, with the fallback.
    Choice choose(const Binning& binning, std::uint32_t n, const Box4& box, const V4& spread, double p_father,
                  int depth) const {
        Choice choice;
        const bool pah_blind = params_.heuristic == Heuristic::pah && !(p_father > 0);
        if (depth < params_.max_non_fallback_levels && !pah_blind) {
            if (params_.orientation == Orientation::all) {
                for (int k = 0; k < 3; ++k) {
                    if (!(spread[k] > 0.0f)) continue;
                    ++choice.tried;
                    const Candidate c = sweep(binning, k, n, probability_);
                    if (c.cost < choice.split.cost) choice.split = c;
                }
                if (choice.split.valid()) return choice;
            } else {
                std::array<double, 3> quality;
                const auto order = orientations(box, quality);
                for (int i = 0; i < 3; ++i) {
                    const int k = order[i];
                    if (!(spread[k] > 0.0f)) continue;
                    ++choice.tried;
                    const Candidate c = sweep(binning, k, n, probability_);
                    if (c.cost < choice.split.cost) choice.split = c;
                    if (!choice.split.valid()) continue;
                    const double q = (choice.split.p_left + choice.split.p_right) / p_father;
                    if (q <= params_.excellent_children_father_hit_probability_ratio) return choice;
                    int next = i + 1;
                    while (next < 3 && !(spread[order[next]] > 0.0f)) ++next;
                    if (next < 3 && quality[order[next]] >= params_.split_plane_quality_threshold) continue;
                    if (q <= params_.acceptable_children_father_hit_probability_ratio) return choice;
                    break;
                }
            }
        }
        // Fallback: SAH on the longest axis that can be split.
        const V4 e = box.hi - box.lo;
        std::array<int, 3> axes = {0, 1, 2};
        std::stable_sort(axes.begin(), axes.end(), [&](int a, int b) { return e[a] > e[b]; });
        const SahProbability sah{1.0 / std::max(double(box.half_area()), 1e-300)};
        choice.strategy = SplitStrategy::fallback;
        choice.split = {};
        for (const int k : axes) {
            if (!(spread[k] > 0.0f)) continue;
            choice.split = sweep(binning, k, n, sah);
            if (!choice.split.valid()) continue;
            // Costs and probabilities are reported under the build's heuristic.
            const Bin* bins = &binning.bins[std::size_t(k) * binning.n];
            Box4 l, r;
            std::uint32_t nl = 0;
            for (int b = 0; b < binning.n; ++b) {
                (b <= choice.split.bin ? l : r).extend(bins[b].box);
                if (b <= choice.split.bin) nl += bins[b].count;
            }
            choice.split.p_left = probability_(l);
            choice.split.p_right = probability_(r);
            choice.split.cost = params_.costs.c_tri * (choice.split.p_left * nl + choice.split.p_right * (n - nl));
            break;
        }
        return choice;
    }

    // Axes in decreasing quality: LSPH, length over the longest length; SPFH, (1 - s_k)^2 with
    // s_k = |v_k| / (|v_x| + |v_y| + |v_z|) and v the area's ray direction at the node's centre.
    std::array<int, 3> orientations(const Box4& box, std::array<double, 3>& quality) const {
        const V4 e = box.hi - box.lo;
        if (params_.orientation == Orientation::longest) {
            const double longest = std::max({e[0], e[1], e[2]});
            for (int k = 0; k < 3; ++k) quality[k] = longest > 0 ? e[k] / longest : 1.0;
        } else {
            const V4 c = (xyz(box.lo) + box.hi) * 0.5f;
            const Vec3 v = area_->direction_at({c[0], c[1], c[2]});
            const double sum = std::fabs(v.x) + std::fabs(v.y) + std::fabs(v.z);
            for (int k = 0; k < 3; ++k) {
                const double s = std::fabs(v[k]) / sum;
                quality[k] = (1 - s) * (1 - s);
            }
        }
        std::array<int, 3> order = {0, 1, 2};
        std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return quality[a] > quality[b]; });
        return order;
    }

    // Moves the primitives left of the split plane to the front (in order) and the others to
    // the back (in reverse order); returns the first right index. Branch-free, through a scratch
    // buffer: which side a primitive goes is data, and mispredicted branches would cost more
    // than the copy.
    std::uint32_t partition(std::uint32_t begin, std::uint32_t end, const BinMap& map, const Candidate& split,
                            Box4& left_c, Box4& right_c) {
        thread_local std::vector<PrimRef> scratch;
        scratch.resize(std::max<std::size_t>(scratch.size(), end - begin));
        std::uint32_t l = 0, r = end - begin;
        const V4 inf = V4{} + kInf, neg_inf = V4{} - kInf;
        Box4 lc = left_c, rc = right_c;  // locals: no aliasing with the stores below
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& p = refs_[i];
            const V4 c = p.key();
            const bool left = map(c, split.axis) <= split.bin;
            scratch[left ? l : r - 1] = p;
            l += left;
            r -= !left;
            lc.extend(Box4(left ? c : inf, left ? c : neg_inf));
            rc.extend(Box4(left ? inf : c, left ? neg_inf : c));
        }
        left_c = lc;
        right_c = rc;
        std::copy(scratch.begin(), scratch.begin() + (end - begin), refs_.begin() + begin);
        return begin + l;
    }

    // Object median along the longest centroid axis (input order breaks ties), for nodes SAH
    // cannot or may not split.
    std::uint32_t median_split(std::uint32_t begin, std::uint32_t end, const Box4& centroids, Box4& left_box,
                               Box4& right_box, Box4& left_c, Box4& right_c) {
        const std::uint32_t mid = begin + (end - begin) / 2;
        const V4 e = centroids.hi - centroids.lo;
        const int axis = e[0] >= e[1] && e[0] >= e[2] ? 0 : (e[1] >= e[2] ? 1 : 2);
        std::nth_element(refs_.begin() + begin, refs_.begin() + mid, refs_.begin() + end,
                         [&](const PrimRef& a, const PrimRef& b) {
                             const float ca = a.key()[axis], cb = b.key()[axis];
                             return ca < cb || (ca == cb && a.id() < b.id());
                         });
        for (std::uint32_t i = begin; i < end; ++i) {
            (i < mid ? left_box : right_box).extend(refs_[i].box);
            (i < mid ? left_c : right_c).extend(refs_[i].key());
        }
        return mid;
    }

    // Lays the temporary tree out depth first: each sibling pair is emitted when its parent
    // is reached, so a left subtree follows its pair directly. The observer hears of each
    // node here, in that order.
    void flatten(Bvh& bvh, BuildObserver* observer) const {
        auto& out = bvh.nodes;
        out.reserve(2 * refs_.size());
        out.resize(2);
        struct Item {
            std::uint32_t tmp, out;
            int depth;
        };
        std::vector<Item> stack{{0, 0, 0}};
        while (!stack.empty()) {
            const Item item = stack.back();
            stack.pop_back();
            const TmpNode& t = tmp_[item.tmp];
            Node& node = out[item.out];
            node.lo = {t.lo[0], t.lo[1], t.lo[2]};
            node.hi = {t.hi[0], t.hi[1], t.hi[2]};
            if (observer) observer->on_node(info(item.tmp, item.out, item.depth));
            if (t.split == 0) {
                node.first = t.begin;
                node.count = t.end - t.begin;
                continue;
            }
            const auto pair = std::uint32_t(out.size());
            node.first = pair;
            node.count = 0;
            out.resize(out.size() + 2);  // invalidates `node`
            stack.push_back({2 * t.split + 1, pair + 1, item.depth + 1});
            stack.push_back({2 * t.split, pair, item.depth + 1});
        }
    }

    NodeInfo info(std::uint32_t tmp, std::uint32_t index, int depth) const {
        const TmpNode& t = tmp_[tmp];
        NodeInfo i;
        i.index = index;
        i.depth = depth;
        i.bounds = aabb(Box4(t.lo, t.hi));
        i.count = t.end - t.begin;
        i.leaf = t.split == 0;
        if (records_.empty()) return i;
        const NodeRecord& r = records_[tmp];
        i.p_father = r.p_father >= 0 ? r.p_father : probability_(Box4(t.lo, t.hi));
        if (i.leaf) return i;
        i.strategy = r.strategy;
        i.orientations_tried = r.orientations_tried;
        i.axis = r.split.axis;
        i.bin = r.split.bin;
        i.split_cost = r.split.cost;
        i.p_left = r.split.p_left;
        i.p_right = r.split.p_right;
        i.seconds = r.seconds;
        return i;
    }

    const BuildParams& params_;
    const InfluenceArea* area_;
    Probability probability_;
    std::vector<PrimRef> refs_;
    std::unique_ptr<TmpNode[]> tmp_;
    std::vector<NodeRecord> records_;  // by temporary index, when an observer listens
};

// Keeps what the builder says of each node, to tell an observer of the tree after the
// optimisation: a node the builder made keeps its strategy and split plane; its box, primitive
// count, depth and probabilities are those it has now.
class NodeRecorder final : public BuildObserver {
public:
    void on_node(const NodeInfo& info) override {
        if (info.index >= built_.size()) built_.resize(info.index + 1);
        built_[info.index] = info;
    }

    void replay(const Bvh& bvh, std::span<const std::uint32_t> origin,
                const std::function<double(const Aabb&)>& probability, const CostConstants& costs,
                BuildObserver& observer) const {
        // Primitives below each node: children follow their parents in the layout.
        std::vector<std::uint32_t> below(bvh.nodes.size(), 0);
        for (std::size_t i = bvh.nodes.size(); i-- > 0;) {
            const Node& n = bvh.nodes[i];
            if (i != 1) below[i] = n.is_leaf() ? n.count : below[n.first] + below[n.first + 1];
        }
        bvh.for_each_node([&](std::uint32_t index, int depth) {
            const Node& n = bvh.nodes[index];
            NodeInfo info;
            if (origin[index] != kReinsertedNode) {
                info = built_[origin[index]];
            } else {
                info.strategy = SplitStrategy::reinsertion;
            }
            info.index = index;
            info.depth = depth;
            info.bounds = n.bounds();
            info.count = below[index];
            info.leaf = n.is_leaf();
            info.p_father = probability(info.bounds);
            if (!info.leaf) {
                info.p_left = probability(bvh.nodes[n.first].bounds());
                info.p_right = probability(bvh.nodes[n.first + 1].bounds());
                info.split_cost = costs.leaf(below[n.first], info.p_left) + costs.leaf(below[n.first + 1], info.p_right);
            }
            observer.on_node(info);
        });
    }

private:
    std::vector<NodeInfo> built_;  // by the index in the tree as built
};

}  // namespace

std::function<double(const Aabb&)> build_probability(const BuildParams& params, const InfluenceArea* area,
                                                     const Aabb& root, const BoxProbabilityFunction* custom) {
    const SahProbability sah{1.0 / std::max(double(Box4(root).half_area()), 1e-300)};
    if (params.heuristic == Heuristic::pah)
        return [pah = AreaProbability{area, params.sah_weight, sah}](const Aabb& b) { return pah(Box4(b)); };
    if (params.heuristic == Heuristic::custom)
        return [f = FunctionProbability{custom}](const Aabb& b) { return f(Box4(b)); };
    return [sah](const Aabb& b) { return sah(Box4(b)); };
}

void BuildParams::validate() const {
    auto fail = [](const std::string& field, const std::string& why) {
        throw ParameterError("build parameter '" + field + "' " + why);
    };
    auto positive_int = [&](const char* field, int v, int lo, int hi) {
        if (v < lo || v > hi)
            fail(field, "must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], got " + std::to_string(v));
    };
    auto non_negative = [&](const char* field, float v) {
        if (!(v >= 0) || std::isinf(v)) fail(field, "must be finite and >= 0, got " + std::to_string(v));
    };
    positive_int("bins", bins, 2, kMaxBins);
    positive_int("max_triangles_per_leaf", max_triangles_per_leaf, 1, 1 << 30);
    positive_int("max_leaf_size", max_leaf_size, max_triangles_per_leaf, 1 << 30);
    positive_int("max_levels", max_levels, 1, kTraversalStackSize - 8);
    positive_int("max_non_fallback_levels", max_non_fallback_levels, 0, 1 << 30);
    positive_int("optimize", optimize, 0, 1 << 20);
    non_negative("max_leaf_cost", max_leaf_cost);
    non_negative("max_leaf_area", max_leaf_area);
    non_negative("max_leaf_hit_probability", max_leaf_hit_probability);
    non_negative("split_plane_quality_threshold", split_plane_quality_threshold);
    non_negative("acceptable_children_father_hit_probability_ratio", acceptable_children_father_hit_probability_ratio);
    non_negative("excellent_children_father_hit_probability_ratio", excellent_children_father_hit_probability_ratio);
    non_negative("c_box", costs.c_box);
    if (!(sah_weight >= 0 && sah_weight <= 1)) fail("sah_weight", "must be in [0, 1], got " + std::to_string(sah_weight));
    if (!(costs.c_tri > 0) || std::isinf(costs.c_tri)) fail("c_tri", "must be finite and > 0");
    if (width != 2 && width != 4 && width != 8) fail("width", "must be 2, 4 or 8, got " + std::to_string(width));
    collapse.validate();
}

Bvh build(std::span<const Aabb> boxes, const BuildParams& params, const InfluenceArea* area, int threads,
          BuildObserver* observer, const BoxProbabilityFunction* custom) {
    params.validate();
    if ((params.heuristic == Heuristic::pah || params.orientation == Orientation::facing) && !area)
        throw ParameterError("build: PAH and SPFH (orientation 'facing') need an influence area");
    if (params.heuristic == Heuristic::custom && (custom == nullptr || !*custom))
        throw ParameterError("build: heuristic 'custom' needs a probability function");
    if (boxes.size() >= (std::size_t(1) << 31)) throw MeshError("build: too many primitives");
    Bvh bvh;
    if (boxes.empty()) {
        if (observer) observer->on_finish(bvh);
        return bvh;
    }
    detail::run_with_threads(threads, [&] {
        using Bounds = std::pair<Box4, Box4>;  // of the boxes, of the centres (exact merge)
        const auto [box, centroids] = tbb::parallel_reduce(
            tbb::blocked_range<std::size_t>(0, boxes.size(), kBinningGrain), Bounds{},
            [&](const auto& r, Bounds acc) {
                for (std::size_t i = r.begin(); i < r.end(); ++i) {
                    const Box4 b(boxes[i]);
                    acc.first.extend(b);
                    acc.second.extend(b.lo + b.hi);
                }
                return acc;
            },
            [](Bounds a, const Bounds& b) {
                a.first.extend(b.first);
                a.second.extend(b.second);
                return a;
            });
        const bool record = observer != nullptr;
        // With the optimisation, the observer hears of the optimised tree's nodes.
        NodeRecorder recorder;
        BuildObserver* heard = params.optimize > 0 && observer ? &recorder : observer;
        const SahProbability sah{1.0 / std::max(double(box.half_area()), 1e-300)};
        // A heuristic is a probability type and one line here.
        switch (params.heuristic) {
            case Heuristic::pah:
                bvh = Builder(boxes, params, area, AreaProbability{area, params.sah_weight, sah}, record)
                          .run(box, centroids, heard);
                break;
            case Heuristic::custom:
                bvh = Builder(boxes, params, area, FunctionProbability{custom}, record).run(box, centroids, heard);
                break;
            case Heuristic::sah: bvh = Builder(boxes, params, area, sah, record).run(box, centroids, heard); break;
        }
        if (params.optimize == 0) return;
        const auto probability = build_probability(params, area, aabb(box), custom);
        const ReinsertionResult result = reinsert(bvh, probability, params.costs, params.optimize, params.max_levels);
        if (!observer) return;
        recorder.replay(bvh, result.origin, probability, params.costs, *observer);
        observer->on_finish(bvh);
    });
    return bvh;
}

}  // namespace bvhlab
