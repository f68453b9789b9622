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
#include <optional>
#include <utility>
#include <stdexcept>
#include <vector>

#include "parallel.h"
#include "simd.h"
#include "bvhlab/paper.h"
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
    bool paper = false;  // the original program's P (paper.h)
    double operator()(const Box4& b) const {
        const double p = paper ? paper_probability(*area, aabb(b)) : area->probability(aabb(b));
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
            bool record, const ReferenceSplitter* splitter)
        : params_(params), area_(area), probability_(probability),
          splitter_(params.spatial_splits ? splitter : nullptr), primitives_(boxes.size()),
          refs_(capacity(boxes.size(), params, splitter_)),
          tmp_(std::make_unique_for_overwrite<TmpNode[]>(2 * refs_.size())) {
        if (record) records_.resize(2 * refs_.size());
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, boxes.size(), kBinningGrain), [&](const auto& r) {
            for (std::size_t i = r.begin(); i < r.end(); ++i) {
                refs_[i].box = Box4(boxes[i]);
                set_lane_bits(refs_[i].box.lo, 3, std::uint32_t(i));
            }
        });
    }

    Bvh run(const Box4& box, const Box4& centroids, BuildObserver* observer) {
        Bvh bvh;
        root_p_ = probability_(box);
        build(0, 0, std::uint32_t(primitives_), std::uint32_t(refs_.size()), box, centroids, 0);
        flatten(bvh, observer);
        if (observer) observer->on_finish(bvh);
        return bvh;
    }

private:
    // Reference slots: one per primitive, and the budget's for duplicates.
    static std::size_t capacity(std::size_t n, const BuildParams& params, const ReferenceSplitter* splitter) {
        return n + (splitter ? std::size_t(double(params.reference_budget) * double(n)) : 0);
    }

    struct Choice {
        Candidate split;
        SplitStrategy strategy = SplitStrategy::heuristic;
        int tried = 0;
    };

    // Node `index` over the references [begin, end), with room for its subtree's duplicated
    // references up to `limit` (spatial splits; without them limit == end).
    void build(std::uint32_t index, std::uint32_t begin, std::uint32_t end, std::uint32_t limit, const Box4& box,
               const Box4& centroids, int depth) {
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
        // A split is worth making unless the node fits a leaf that costs no more.
        const auto worth = [&](double split_cost) {
            return params_.always_split || !fits || costs.leaf(n, p_father) > costs.interior(2, p_father) + split_cost;
        };
        const V4 spread = centroids.hi - centroids.lo;
        const int nb = bins_for(n, params_.bins);
        Box4 left_box, right_box, left_c, right_c;
        Choice choice;
        std::optional<BinMap> map;
        const Binning* binning = nullptr;
        thread_local Binning scratch;
        std::unique_ptr<Binning> large;
        if (spread[0] > 0.0f || spread[1] > 0.0f || spread[2] > 0.0f) {
            map.emplace(centroids, nb);
            binning = &bin(begin, end, *map, scratch, large);
            choice = choose(*binning, n, box, spread, p_father, depth);
            if (choice.split.valid()) {
                const Bin* bins = &binning->bins[std::size_t(choice.split.axis) * nb];
                for (int b = 0; b < nb; ++b) (b <= choice.split.bin ? left_box : right_box).extend(bins[b].box);
            }
        }
        const bool object = choice.split.valid();
        const double object_cost = object ? choice.split.cost : kInf;
        std::uint32_t right = 0, nl = 0, nr = 0;  // where the right child's references start; the counts
        // Spatial splits where there is room for duplicates, and the object split (if any) is the
        // heuristic's and its children overlap.
        const bool try_spatial =
            splitter_ && limit - begin > n &&
            (!object || (choice.strategy == SplitStrategy::heuristic && overlapping(left_box, right_box)));
        if (try_spatial) {
            const unsigned axes = !object || params_.orientation == Orientation::all ? 7u : 1u << choice.split.axis;
            const Candidate spatial = spatial_split(begin, end, box, nb, axes);
            if (spatial.valid() && spatial.cost < object_cost) {
                if (!worth(spatial.cost)) return;
                Box4 sl, sr, slc, src;
                right = spatial_partition(begin, end, limit, box, spatial, nl, nr, sl, sr, slc, src);
                if (right != 0) {
                    choice = {spatial, SplitStrategy::spatial, choice.tried};
                    left_box = sl, right_box = sr, left_c = slc, right_c = src;
                }
            }
        }
        if (right == 0 && object) {
            if (!worth(object_cost)) return;
            const std::uint32_t mid = partition(begin, end, *map, choice.split, left_c, right_c);
            right = place_right(begin, mid, end, limit);
            nl = mid - begin, nr = end - mid;
        }
        if (right == 0) {  // the centroids cannot be told apart
            if (fits) return;
            choice = {};
            choice.strategy = SplitStrategy::median;
            left_box = right_box = left_c = right_c = Box4{};
            const std::uint32_t mid = median_split(begin, end, centroids, left_box, right_box, left_c, right_c);
            right = place_right(begin, mid, end, limit);
            nl = mid - begin, nr = end - mid;
        }
        node.split = right;
        if (!records_.empty()) {
            NodeRecord& r = records_[index];
            r.strategy = choice.strategy;
            r.orientations_tried = choice.tried;
            r.split = choice.split;
            if (choice.strategy == SplitStrategy::median) {
                r.split.p_left = probability_(left_box);
                r.split.p_right = probability_(right_box);
                r.split.cost = c_tri * (r.split.p_left * nl + r.split.p_right * nr);
            }
            r.seconds = clock.seconds();
        }

        auto build_left = [&] { build(2 * right, begin, begin + nl, right, left_box, left_c, depth + 1); };
        auto build_right = [&] { build(2 * right + 1, right, right + nr, limit, right_box, right_c, depth + 1); };
        if (n >= params_.parallel_threshold) {
            tbb::parallel_invoke(build_left, build_right);
        } else {
            build_left();
            build_right();
        }
    }

    // Whether an object split's children overlap enough for spatial splits to be weighed: P of
    // their boxes' intersection over P of the root above spatial_alpha.
    bool overlapping(const Box4& a, const Box4& b) const {
        const Box4 both(vmax(a.lo, b.lo), vmin(a.hi, b.hi));
        for (int k = 0; k < 3; ++k)
            if (!(both.lo[k] <= both.hi[k])) return false;
        return probability_(both) > double(params_.spatial_alpha) * root_p_;
    }

    // The right child's references [mid, end) moved up so that each child has room for its
    // share of the free slots up to `limit` (in proportion to its references); returns where
    // they start. No move without spatial splits. Every interior node's right child starts at
    // a different slot, so the children's temporary indices (2 right, 2 right + 1) are unique.
    std::uint32_t place_right(std::uint32_t begin, std::uint32_t mid, std::uint32_t end, std::uint32_t limit) {
        const std::uint64_t nl = mid - begin, n = end - begin, spare = (limit - begin) - n;
        const auto right = std::uint32_t(mid + spare * nl / n);
        if (right != mid)
            std::copy_backward(refs_.begin() + mid, refs_.begin() + end, refs_.begin() + (right + (end - mid)));
        return right;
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
        large = reduce_bins(begin, end, *identity,
                            [&](Binning& acc, std::uint32_t b, std::uint32_t e) { bin_range(acc, map, b, e); });
        return *large;
    }

    // The bins of [begin, end) by a parallel reduction from `identity` (empty bins): exact
    // merges, so the same bins for any split of the work.
    template <class Bins, class Fill>
    static std::unique_ptr<Bins> reduce_bins(std::uint32_t begin, std::uint32_t end, const Bins& identity,
                                             const Fill& fill) {
        return std::make_unique<Bins>(tbb::parallel_reduce(
            tbb::blocked_range<std::uint32_t>(begin, end, kBinningGrain), identity,
            [&](const tbb::blocked_range<std::uint32_t>& r, Bins acc) {
                fill(acc, r.begin(), r.end());
                return acc;
            },
            [](Bins a, const Bins& b) {
                a.merge(b);
                return a;
            }));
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
    Candidate sweep(const Binning& binning, int axis, const P& probability) const {
        const Bin* bins = &binning.bins[std::size_t(axis) * binning.n];
        const auto count = [&](int b) { return bins[b].count; };
        return cheapest_plane(
            axis, binning.n, [&](int b) -> const Box4& { return bins[b].box; }, count, count, probability);
    }

    // The cheapest of the planes between nb bins on `axis` under P: plane b (between bins b and
    // b + 1) has the bins 0..b on its left, with the references that start there (enter), and
    // the bins b + 1.. on its right, with those that end there (exit); for object bins both
    // are the bin's count. Planes after a bin with nothing in it repeat the one before (passed
    // over), and planes with no reference on a side split nothing.
    template <class BoxOf, class Enter, class Exit, class P>
    Candidate cheapest_plane(int axis, int nb, const BoxOf& box_of, const Enter& enter, const Exit& exit,
                             const P& probability) const {
        std::array<BoxCorners, kMaxBins> right;
        std::array<std::uint32_t, kMaxBins> right_n;
        Box4 acc;
        std::uint32_t count = 0;
        for (int b = nb - 1; b > 0; --b) {
            count += exit(b);
            acc.extend(box_of(b));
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
            const Box4& box = box_of(b);
            if (!(box.lo[axis] <= box.hi[axis])) continue;
            acc.extend(box);
            count += enter(b);
            if (right_n[b + 1] == 0) break;
            if (count == 0) continue;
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
                    const Candidate c = sweep(binning, k, probability_);
                    if (c.cost < choice.split.cost) choice.split = c;
                }
                if (choice.split.valid()) return choice;
            } else {
                std::array<double, 3> quality;
                const auto order = split_orientations(params_.orientation, aabb(box), area_, quality);
                for (int i = 0; i < 3; ++i) {
                    const int k = order[i];
                    if (!(spread[k] > 0.0f)) continue;
                    ++choice.tried;
                    const Candidate c = sweep(binning, k, probability_);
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
            choice.split = sweep(binning, k, sah);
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

    // Spatial bins of one axis: the clipped parts of the references in each, and how many
    // references start and end in each. Merging is exact, as for Binning.
    struct SpatialBinning {
        int n = 0;
        unsigned axes = 0;
        std::array<Box4, 3 * kMaxBins> box;
        std::array<std::uint32_t, 3 * kMaxBins> enter, exit;
        void reset(int count, unsigned which) {
            n = count;
            axes = which;
            for (int i = 0; i < 3 * n; ++i) box[i] = Box4{}, enter[i] = exit[i] = 0;
        }
        void merge(const SpatialBinning& o) {
            for (int i = 0; i < 3 * n; ++i) {
                box[i].extend(o.box[i]);
                enter[i] += o.enter[i];
                exit[i] += o.exit[i];
            }
        }
    };

    // The position of plane b (between spatial bins b and b + 1) on an axis of the node's box.
    static float plane(const Box4& box, int axis, int b, int nb) {
        return box.lo[axis] + (box.hi[axis] - box.lo[axis]) * (float(b + 1) / float(nb));
    }

    // Chopped binning: a reference that spans several bins adds to each the part of its box
    // between the bin's planes. (Clipping the primitive itself to every bin, as Stich et al.
    // do, made the build 3x slower for 1% of the tree's cost on Sponza; the split that is made
    // clips the primitive exactly, spatial_partition.)
    void spatial_bin_range(SpatialBinning& sb, const Box4& box, std::uint32_t begin, std::uint32_t end) const {
        const int nb = sb.n;
        for (int k = 0; k < 3; ++k) {
            if (!(sb.axes >> k & 1u)) continue;
            const float lo = box.lo[k], scale = float(nb) / (box.hi[k] - box.lo[k]);
            Box4* bins = &sb.box[std::size_t(k) * nb];
            std::array<float, kMaxBins> planes;
            for (int b = 0; b + 1 < nb; ++b) planes[b] = plane(box, k, b, nb);
            for (std::uint32_t i = begin; i < end; ++i) {
                const PrimRef& r = refs_[i];
                const int first = std::clamp(int((r.box.lo[k] - lo) * scale), 0, nb - 1);
                const int last = std::clamp(int((r.box.hi[k] - lo) * scale), first, nb - 1);
                ++sb.enter[std::size_t(k) * nb + first];
                ++sb.exit[std::size_t(k) * nb + last];
                Box4 part(xyz(r.box.lo), r.box.hi);
                for (int b = first; b <= last; ++b) {
                    Box4 slab = part;
                    if (b > first) slab.lo[k] = planes[b - 1];
                    if (b < last) slab.hi[k] = planes[b];
                    bins[b].extend(slab);
                }
            }
        }
    }

    // The cheapest spatial split on the given axes (bits), under the heuristic.
    Candidate spatial_split(std::uint32_t begin, std::uint32_t end, const Box4& box, int nb, unsigned axes) const {
        for (int k = 0; k < 3; ++k)
            if (!(box.hi[k] > box.lo[k])) axes &= ~(1u << k);
        if (axes == 0) return {};
        thread_local SpatialBinning local;
        std::unique_ptr<SpatialBinning> large;
        const SpatialBinning* sb = &local;
        if (end - begin < params_.parallel_threshold) {
            local.reset(nb, axes);
            spatial_bin_range(local, box, begin, end);
        } else {
            auto identity = std::make_unique<SpatialBinning>();
            identity->reset(nb, axes);
            large = reduce_bins(begin, end, *identity, [&](SpatialBinning& acc, std::uint32_t b, std::uint32_t e) {
                spatial_bin_range(acc, box, b, e);
            });
            sb = large.get();
        }
        Candidate best;
        for (int k = 0; k < 3; ++k) {
            if (!(axes >> k & 1u)) continue;
            const std::size_t at = std::size_t(k) * nb;
            const Candidate c = cheapest_plane(
                k, nb, [&](int b) -> const Box4& { return sb->box[at + b]; }, [&](int b) { return sb->enter[at + b]; },
                [&](int b) { return sb->exit[at + b]; }, probability_);
            if (c.cost < best.cost) best = c;
        }
        return best;
    }

    // Splits the references at the spatial split's plane: those wholly on one side go there,
    // those across it are clipped to both sides. Returns where the right child's references
    // start (see place_right), or 0 when the split would leave a side empty or the references
    // would not fit below `limit`.
    std::uint32_t spatial_partition(std::uint32_t begin, std::uint32_t end, std::uint32_t limit, const Box4& box,
                                    const Candidate& split, std::uint32_t& nl, std::uint32_t& nr, Box4& left_box,
                                    Box4& right_box, Box4& left_c, Box4& right_c) {
        thread_local std::vector<PrimRef> left, right;
        left.clear();
        right.clear();
        const int k = split.axis;
        const float position = plane(box, k, split.bin, bins_for(end - begin, params_.bins));
        const auto add = [](std::vector<PrimRef>& side, std::uint32_t id, const Aabb& part) {
            PrimRef& r = side.emplace_back();
            r.box = Box4(part);
            set_lane_bits(r.box.lo, 3, id);
        };
        for (std::uint32_t i = begin; i < end; ++i) {
            const PrimRef& r = refs_[i];
            if (r.box.hi[k] <= position) {
                left.push_back(r);
            } else if (r.box.lo[k] >= position) {
                right.push_back(r);
            } else {
                Aabb l, rr;
                (*splitter_)(r.id(), aabb(r.box), k, position, l, rr);
                if (l.empty() && rr.empty()) {  // nothing of it in the box: keep it whole
                    left.push_back(r);
                    continue;
                }
                if (!l.empty()) add(left, r.id(), l);
                if (!rr.empty()) add(right, r.id(), rr);
            }
        }
        nl = std::uint32_t(left.size());
        nr = std::uint32_t(right.size());
        if (nl == 0 || nr == 0 || std::uint64_t(nl) + nr > limit - begin) return 0;
        for (const PrimRef& r : left) left_box.extend(r.box), left_c.extend(r.key());
        for (const PrimRef& r : right) right_box.extend(r.box), right_c.extend(r.key());
        const auto mid = std::copy(left.begin(), left.end(), refs_.begin() + begin);
        std::copy(right.begin(), right.end(), mid);
        return place_right(begin, begin + nl, begin + nl + nr, limit);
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
    // is reached, so a left subtree follows its pair directly, and the leaves' primitives in
    // leaf order. The observer hears of each node here, in that order.
    void flatten(Bvh& bvh, BuildObserver* observer) const {
        auto& out = bvh.nodes;
        out.reserve(2 * refs_.size());
        bvh.prim_ids.reserve(primitives_);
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
                node.first = std::uint32_t(bvh.prim_ids.size());
                node.count = t.end - t.begin;
                for (std::uint32_t i = t.begin; i < t.end; ++i) bvh.prim_ids.push_back(refs_[i].id());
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
    const ReferenceSplitter* splitter_;  // with spatial splits
    std::size_t primitives_;
    double root_p_ = 0;
    std::vector<PrimRef> refs_;  // in leaf ranges, with free slots between them (spatial splits)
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
                info.split_cost =
                    costs.leaf(below[n.first], info.p_left) + costs.leaf(below[n.first + 1], info.p_right);
            }
            observer.on_node(info);
        });
    }

private:
    std::vector<NodeInfo> built_;  // by the index in the tree as built
};

}  // namespace

std::array<int, 3> split_orientations(Orientation orientation, const Aabb& box, const InfluenceArea* area,
                                      std::array<double, 3>& quality) {
    const Vec3 e = box.extent();
    if (orientation != Orientation::facing) {
        const double longest = std::max({e.x, e.y, e.z});
        for (int k = 0; k < 3; ++k) quality[std::size_t(k)] = longest > 0 ? e[k] / longest : 1.0;
    } else {
        const Vec3 v = area->direction_at(box.center());
        const double sum = std::fabs(v.x) + std::fabs(v.y) + std::fabs(v.z);
        for (int k = 0; k < 3; ++k) {
            const double s = std::fabs(v[k]) / sum;
            quality[std::size_t(k)] = (1 - s) * (1 - s);
        }
    }
    std::array<int, 3> order = {0, 1, 2};
    std::stable_sort(order.begin(), order.end(),
                     [&](int a, int b) { return quality[std::size_t(a)] > quality[std::size_t(b)]; });
    return order;
}

std::function<double(const Aabb&)> build_probability(const BuildParams& params, const InfluenceArea* area,
                                                     const Aabb& root, const BoxProbabilityFunction* custom) {
    const SahProbability sah{1.0 / std::max(double(Box4(root).half_area()), 1e-300)};
    if (params.heuristic == Heuristic::pah)
        return [pah = AreaProbability{area, params.sah_weight, sah, params.paper_probability}](const Aabb& b) {
            return pah(Box4(b));
        };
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
    non_negative("spatial_alpha", spatial_alpha);
    if (!(reference_budget >= 0 && reference_budget <= 16))
        fail("reference_budget", "must be in [0, 16], got " + std::to_string(reference_budget));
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

BuildParams BuildParams::preset(Quality quality) {
    BuildParams params;
    switch (quality) {
        case Quality::fast:
            params.bins = 8;
            params.max_triangles_per_leaf = 8;
            break;
        case Quality::medium: break;
        case Quality::high:
            params.spatial_splits = true;
            params.optimize = 3;
            break;
    }
    return params;
}

Bvh build(std::span<const Aabb> boxes, const BuildParams& params, const InfluenceArea* area, int threads,
          BuildObserver* observer, const BoxProbabilityFunction* custom, const ReferenceSplitter* splitter) {
    params.validate();
    if (params.spatial_splits && (splitter == nullptr || !*splitter))
        throw ParameterError("build: spatial splits need a reference splitter (TriangleBvh gives one)");
    if ((params.heuristic == Heuristic::pah || params.orientation == Orientation::facing) && !area)
        throw ParameterError("build: PAH and SPFH (orientation 'facing') need an influence area");
    if (params.heuristic == Heuristic::custom && (custom == nullptr || !*custom))
        throw ParameterError("build: heuristic 'custom' needs a probability function");
    if (boxes.size() >= (std::size_t(1) << 31) ||
        (params.spatial_splits && double(boxes.size()) * (1.0 + params.reference_budget) >= double(1u << 31)))
        throw MeshError("build: too many primitives");
    if (params.paper_splits) {  // the original's builder, splitting at the boxes' centres
        std::vector<Vec3> centres(boxes.size());
        for (std::size_t i = 0; i < boxes.size(); ++i) centres[i] = boxes[i].center();
        return paper_build(boxes, centres, params, area, observer);
    }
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
                bvh = Builder(boxes, params, area, AreaProbability{area, params.sah_weight, sah, params.paper_probability},
                              record, splitter)
                          .run(box, centroids, heard);
                break;
            case Heuristic::custom:
                bvh = Builder(boxes, params, area, FunctionProbability{custom}, record, splitter)
                          .run(box, centroids, heard);
                break;
            case Heuristic::sah:
                bvh = Builder(boxes, params, area, sah, record, splitter).run(box, centroids, heard);
                break;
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
