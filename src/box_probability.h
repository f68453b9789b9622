// The builder's P(box), one type a heuristic: SAH's surface area ratio, PAH's exact hit
// probability under an influence area, and a function the caller gives. The builder is
// instantiated for each, so P is inlined into its sweeps.
#pragma once

#include <span>

#include "bvhlab/area.h"
#include "bvhlab/build.h"
#include "bvhlab/paper.h"
#include "split.h"

namespace bvhlab::detail {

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

}  // namespace bvhlab::detail
