// libFuzzer target: saved trees from bytes. The input is a file's payload; the target wraps
// it in a valid header and checksum, so that what is fuzzed is the load's structure checks.
// A load either throws ArchiveError or gives a tree that every query traces without leaving
// its arrays (AddressSanitizer watches).
#include <vector>

#include "bvhlab/triangle_bvh.h"

using namespace bvhlab;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    ArchiveWriter file(ArchiveKind::triangle_bvh);
    file.bytes(data, size);
    try {
        const TriangleBvh bvh = TriangleBvh::load(file.finish(), "fuzz input");
        std::vector<Ray> rays;
        for (int i = 0; i < 16; ++i) {
            const float s = float(i) - 8;
            rays.push_back({{s, 0.5f * s, -10}, 0, {0.01f * s, 0.02f, 1}, kInf});
            rays.push_back({{0, 0, 0}, -1e30f, {1, float(i % 3) - 1, float(i % 5) - 2}, kInf});
        }
        std::vector<Hit> hits(rays.size());
        std::vector<TraversalStats> stats(rays.size());
        std::vector<std::uint32_t> counts(rays.size());
        for (const Mode mode : {Mode::closest, Mode::any, Mode::all}) {
            bvh.intersect(rays, mode, hits, stats, counts, 1);
            if (mode != Mode::all) bvh.intersect(rays, mode, hits, {}, {}, 1, RayOrder::coherent);
        }
        (void)bvh.sah_cost();
    } catch (const ArchiveError&) {
    }
    return 0;
}
