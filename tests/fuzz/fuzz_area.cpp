// libFuzzer target: influence areas and boxes from bytes. Bad parameters must be refused with
// std::invalid_argument; a probability must be a number in [0, 1], and 1 (to rounding) for a
// box that holds the whole volume.
#include <cmath>
#include <cstdlib>
#include <memory>
#include <stdexcept>

#include "bvhlab/area.h"
#include "input.h"

using namespace bvhlab;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    fuzz::Input in(data, size);
    std::uint8_t config = 0;
    if (!in.read(config)) return 0;
    const bool grid = config & 0x80;
    float p[11];
    for (float& x : p)
        if (!in.coordinate(x, grid)) return 0;
    std::unique_ptr<InfluenceArea> area;
    try {
        if (config & 1) {
            area = std::make_unique<PlaneArea>(Vec3{p[0], p[1], p[2]}, Vec3{p[3], p[4], p[5]}, p[6], p[7], p[8],
                                               Vec3{0, 1, 0});
        } else {
            const auto distribution = config & 2 ? PointDistribution::angles : PointDistribution::image;
            area = std::make_unique<PointArea>(Vec3{p[0], p[1], p[2]}, Vec3{p[3], p[4], p[5]}, p[6] * 8, p[7] * 8,
                                               p[8], p[9], Vec3{0, 1, 0}, distribution);
        }
    } catch (const std::invalid_argument&) {
        return 0;
    }
    Vec3 lo, hi;
    while (in.coordinate(lo.x, grid) && in.coordinate(lo.y, grid) && in.coordinate(lo.z, grid) &&
           in.coordinate(hi.x, grid) && in.coordinate(hi.y, grid) && in.coordinate(hi.z, grid)) {
        if (!(std::isfinite(lo.x) && std::isfinite(lo.y) && std::isfinite(lo.z) && std::isfinite(hi.x) &&
              std::isfinite(hi.y) && std::isfinite(hi.z)))
            continue;
        const Aabb box{min(lo, hi), max(lo, hi)};
        const double prob = area->probability(box);
        if (!(prob >= 0 && prob <= 1)) std::abort();
        if (box.contains(area->bounds()) && prob < 1 - 1e-6) std::abort();
        (void)area->contains(lo);
        (void)area->meets(box);
    }
    return 0;
}
