// Times bvhlab against Embree 3 on one mesh and one ray set, in one process and one harness:
// build (rtcCommitScene, medium quality unless asked otherwise, against the TriangleBvh constructor of the given
// width) and single-ray closest-hit queries (rtcIntersect1 against TriangleBvh::intersect; also
// Embree's coherent stream, rtcIntersect1M with the coherent flag, on the same rays).
// Input: a binary file written by bench/vs_embree.py. Output: one JSON object on stdout.
#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "bvhlab/reference.h"
#include "bvhlab/triangle_bvh.h"

using namespace bvhlab;
using Clock = std::chrono::steady_clock;

namespace {

struct Input {
    std::vector<Vec3> vertices;
    std::vector<Face> faces;
    std::vector<Ray> rays;
};

Input read_input(const char* path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error(std::string("cannot open ") + path);
    std::uint64_t n[3];
    in.read(reinterpret_cast<char*>(n), sizeof(n));
    Input input;
    input.vertices.resize(n[0]);
    input.faces.resize(n[1]);
    input.rays.resize(n[2]);
    in.read(reinterpret_cast<char*>(input.vertices.data()), std::streamsize(n[0] * sizeof(Vec3)));
    in.read(reinterpret_cast<char*>(input.faces.data()), std::streamsize(n[1] * sizeof(Face)));
    in.read(reinterpret_cast<char*>(input.rays.data()), std::streamsize(n[2] * sizeof(Ray)));
    if (!in) throw std::runtime_error(std::string("truncated input ") + path);
    return input;
}

template <class F>
double median_seconds(int repeats, F&& f) {
    std::vector<double> times;
    for (int i = 0; i < repeats; ++i) {
        const auto start = Clock::now();
        f();
        times.push_back(std::chrono::duration<double>(Clock::now() - start).count());
    }
    std::sort(times.begin(), times.end());
    return times[times.size() / 2];
}

struct Embree {
    RTCDevice device;
    RTCScene scene = nullptr;

    Embree(const Input& input, int threads, RTCBuildQuality quality) {
        const std::string config = "threads=" + std::to_string(threads);
        device = rtcNewDevice(threads > 0 ? config.c_str() : nullptr);
        if (!device) throw std::runtime_error("rtcNewDevice failed");
        scene = rtcNewScene(device);
        rtcSetSceneBuildQuality(scene, quality);
        RTCGeometry geom = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_TRIANGLE);
        rtcSetGeometryBuildQuality(geom, quality);
        auto* vb = static_cast<float*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                                               3 * sizeof(float), input.vertices.size()));
        std::copy_n(&input.vertices[0].x, 3 * input.vertices.size(), vb);
        auto* ib = static_cast<unsigned*>(rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                                                  3 * sizeof(unsigned), input.faces.size()));
        std::copy_n(&input.faces[0][0], 3 * input.faces.size(), ib);
        rtcCommitGeometry(geom);
        rtcAttachGeometry(scene, geom);
        rtcReleaseGeometry(geom);
    }
    ~Embree() {
        rtcReleaseScene(scene);
        rtcReleaseDevice(device);
    }
    void commit() { rtcCommitScene(scene); }

    static RTCRayHit to_embree(const Ray& r) {
        RTCRayHit rh{};
        rh.ray.org_x = r.org.x, rh.ray.org_y = r.org.y, rh.ray.org_z = r.org.z;
        rh.ray.dir_x = r.dir.x, rh.ray.dir_y = r.dir.y, rh.ray.dir_z = r.dir.z;
        rh.ray.tnear = r.tmin;
        rh.ray.tfar = r.tmax;
        rh.ray.mask = ~0u;
        rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
        return rh;
    }
    static Hit from_embree(const RTCRayHit& rh) {
        if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return {};
        return {rh.ray.tfar, std::int32_t(rh.hit.primID), rh.hit.u, rh.hit.v};
    }

    Hit intersect(const Ray& r) const {
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        RTCRayHit rh = to_embree(r);
        rtcIntersect1(scene, &context, &rh);
        return from_embree(rh);
    }

    // Any hit (a shadow ray's question): rtcOccluded1 sets tfar to -inf on a hit.
    bool occluded(const Ray& r) const {
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        RTCRay ray = to_embree(r).ray;
        rtcOccluded1(scene, &context, &ray);
        return ray.tfar < 0 && std::isinf(ray.tfar);
    }

    // Embree's stream of single rays (rtcIntersect1M) flagged coherent, kStream rays a call.
    static constexpr std::size_t kStream = 256;
    void intersect_stream(const Ray* rays, std::size_t n, Hit* hits) const {
        RTCIntersectContext context;
        rtcInitIntersectContext(&context);
        context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        RTCRayHit rh[kStream];
        for (std::size_t i = 0; i < n; ++i) rh[i] = to_embree(rays[i]);
        rtcIntersect1M(scene, &context, rh, unsigned(n), sizeof(RTCRayHit));
        for (std::size_t i = 0; i < n; ++i) hits[i] = from_embree(rh[i]);
    }
};

template <class Query>
void trace_all(const std::vector<Ray>& rays, std::vector<Hit>& hits, Query&& query) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, rays.size(), 256), [&](const auto& r) {
        for (std::size_t i = r.begin(); i < r.end(); ++i) hits[i] = query(rays[i]);
    });
}

}  // namespace

// Embree's build quality for each of bvhlab's (kQualityNames): fast is Embree's low.
constexpr std::array<RTCBuildQuality, 3> kEmbreeQualities = {RTC_BUILD_QUALITY_LOW, RTC_BUILD_QUALITY_MEDIUM,
                                                             RTC_BUILD_QUALITY_HIGH};

int main(int argc, char** argv) {
    if (argc < 3) {
        std::fprintf(stderr,
                     "usage: %s INPUT THREADS [REPEATS [NAME=VALUE ...]]\n"
                     "  quality=fast|medium|high (first: a preset the others change)\n"
                     "  width=2|4|8 collapse_node_cost=C collapse_leaf_size=N optimize=ROUNDS spatial_splits=0|1\n"
                     "  max_triangles_per_leaf=N\n"
                     "  spatial_alpha=A (bvhlab's build)\n"
                     "  embree_quality=fast|medium|high (Embree's build: low, medium, high)\n",
                     argv[0]);
        return 2;
    }
    const Input input = read_input(argv[1]);
    const int threads = std::stoi(argv[2]);
    const int repeats = argc > 3 ? std::stoi(argv[3]) : 5;
    BuildParams params;
    RTCBuildQuality quality = RTC_BUILD_QUALITY_MEDIUM;
    for (int i = 4; i < argc; ++i) {
        const std::string arg = argv[i];
        const std::size_t eq = arg.find('=');
        const std::string name = arg.substr(0, eq), value = eq == std::string::npos ? "" : arg.substr(eq + 1);
        const auto named = std::find(kQualityNames.begin(), kQualityNames.end(), value);
        const bool quality_name = named != kQualityNames.end();
        const auto quality_index = std::size_t(named - kQualityNames.begin());
        if (name == "quality" && quality_name) params = BuildParams::preset(Quality(quality_index));
        else if (name == "embree_quality" && quality_name) quality = kEmbreeQualities[quality_index];
        else if (name == "width") params.width = std::stoi(value);
        else if (name == "collapse_node_cost") params.collapse.node_cost = std::stod(value);
        else if (name == "collapse_leaf_size") params.collapse.max_leaf_size = std::stoi(value);
        else if (name == "optimize") params.optimize = std::stoi(value);
        else if (name == "max_triangles_per_leaf") params.max_triangles_per_leaf = std::stoi(value);
        else if (name == "spatial_splits") params.spatial_splits = std::stoi(value) != 0;
        else if (name == "spatial_alpha") params.spatial_alpha = std::stof(value);
        else {
            std::fprintf(stderr, "unknown option %s\n", arg.c_str());
            return 2;
        }
    }
    const Mesh mesh{input.vertices, input.faces};
    tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);

    double build_bvhlab = 0, build_embree = 0, trace_bvhlab = 0, trace_embree = 0;
    std::vector<Hit> ours(input.rays.size()), theirs(input.rays.size());
    // The two builders take turns too, as the tracers below do. Embree's build is rtcCommitScene
    // alone, without device and buffer set-up.
    std::vector<double> builds, commits;
    for (int i = 0; i < repeats; ++i) {
        auto start = Clock::now();
        arena.execute([&] { TriangleBvh built(mesh, params, threads); });
        builds.push_back(std::chrono::duration<double>(Clock::now() - start).count());
        Embree e(input, threads, quality);
        start = Clock::now();
        arena.execute([&] { e.commit(); });
        commits.push_back(std::chrono::duration<double>(Clock::now() - start).count());
    }
    std::sort(builds.begin(), builds.end());
    std::sort(commits.begin(), commits.end());
    build_bvhlab = builds[builds.size() / 2];
    build_embree = commits[commits.size() / 2];

    const TriangleBvh bvh(mesh, params, threads);
    Embree embree(input, threads, quality);
    embree.commit();
    // The two tracers take turns, so that a change in the machine's load hits both alike.
    std::vector<double> ours_s, coherent_s, theirs_s, stream_s, occluded_s;
    std::vector<Hit> streamed(input.rays.size()), coherent(input.rays.size());
    std::vector<char> occluded(input.rays.size());
    arena.execute([&] {
        for (int i = 0; i < repeats; ++i) {
            // The batch call as the rays are given (each ray checked; neighbours of one direction
            // close together go as packets), against rtcIntersect1 ray by ray.
            ours_s.push_back(median_seconds(1, [&] {
                bvh.intersect(input.rays, Mode::closest, ours, {}, {}, threads, RayOrder::caller);
            }));
            // The batch call in its coherent order (a Morton sort, packets of rays of one direction).
            coherent_s.push_back(median_seconds(1, [&] {
                bvh.intersect(input.rays, Mode::closest, coherent, {}, {}, threads, RayOrder::coherent);
            }));
            theirs_s.push_back(median_seconds(1, [&] {
                trace_all(input.rays, theirs, [&](const Ray& r) { return embree.intersect(r); });
            }));
            occluded_s.push_back(median_seconds(1, [&] {
                tbb::parallel_for(tbb::blocked_range<std::size_t>(0, input.rays.size(), 256), [&](const auto& r) {
                    for (std::size_t k = r.begin(); k < r.end(); ++k) occluded[k] = embree.occluded(input.rays[k]);
                });
            }));
            stream_s.push_back(median_seconds(1, [&] {
                const std::size_t blocks = (input.rays.size() + Embree::kStream - 1) / Embree::kStream;
                tbb::parallel_for(tbb::blocked_range<std::size_t>(0, blocks), [&](const auto& r) {
                    for (std::size_t b = r.begin(); b < r.end(); ++b) {
                        const std::size_t first = b * Embree::kStream;
                        const std::size_t n = std::min(Embree::kStream, input.rays.size() - first);
                        embree.intersect_stream(&input.rays[first], n, &streamed[first]);
                    }
                });
            }));
        }
    });
    std::sort(ours_s.begin(), ours_s.end());
    std::sort(coherent_s.begin(), coherent_s.end());
    std::sort(theirs_s.begin(), theirs_s.end());
    std::sort(stream_s.begin(), stream_s.end());
    std::sort(occluded_s.begin(), occluded_s.end());
    const double trace_occluded = occluded_s[occluded_s.size() / 2];
    std::size_t occluded_differ = 0;  // rtcOccluded1 against Embree's own closest hits
    for (std::size_t i = 0; i < theirs.size(); ++i) occluded_differ += bool(occluded[i]) != theirs[i].found();
    trace_bvhlab = ours_s[ours_s.size() / 2];
    trace_embree = theirs_s[theirs_s.size() / 2];
    const double trace_stream = stream_s[stream_s.size() / 2];
    const double trace_coherent = coherent_s[coherent_s.size() / 2];
    std::size_t coherent_differ = 0;  // the coherent batch against the same tree ray by ray, to the bit
    for (std::size_t i = 0; i < ours.size(); ++i)
        coherent_differ += coherent[i].prim != ours[i].prim || coherent[i].t != ours[i].t ||
                           coherent[i].u != ours[i].u || coherent[i].v != ours[i].v;

    // Rays whose answers differ are settled by brute force: `wrong` counts bvhlab's errors.
    std::size_t differ = 0, wrong = 0, other_prim = 0, hits = 0;
    for (std::size_t i = 0; i < ours.size(); ++i) {
        hits += ours[i].found();
        const float tol = 1e-4f * std::max(1.0f, std::fabs(ours[i].t));
        if (ours[i].found() != theirs[i].found() || (ours[i].found() && std::fabs(ours[i].t - theirs[i].t) > tol)) {
            const Hit truth = brute_force_intersect(mesh, input.rays[i], Mode::closest);
            const bool ours_right = truth.prim == ours[i].prim && truth.t == ours[i].t;
            wrong += !ours_right;
            if (differ++ < 5)
                std::fprintf(stderr, "ray %zu: bvhlab t %.9g prim %d, Embree t %.9g prim %d, brute force t %.9g prim %d\n",
                             i, ours[i].t, ours[i].prim, theirs[i].t, theirs[i].prim, truth.t, truth.prim);
        } else if (ours[i].prim != theirs[i].prim) {
            ++other_prim;
        }
    }
    std::printf(
        "{\"build_bvhlab_s\": %.6g, \"build_embree_s\": %.6g, \"trace_bvhlab_s\": %.6g, \"trace_embree_s\": %.6g, "
        "\"trace_embree_stream_s\": %.6g, \"trace_embree_occluded_s\": %.6g, \"occluded_differ\": %zu, "
        "\"trace_bvhlab_coherent_s\": %.6g, \"coherent_differ\": %zu, "
        "\"rays\": %zu, \"hits\": %zu, \"differ\": %zu, \"wrong\": %zu, \"tie_prims\": %zu, \"sah_cost\": %.6g, "
        "\"nodes\": %zu, \"width\": %d}\n",
        build_bvhlab, build_embree, trace_bvhlab, trace_embree, trace_stream, trace_occluded, occluded_differ,
        trace_coherent, coherent_differ, ours.size(),
        hits, differ, wrong, other_prim,
        bvh.sah_cost(), bvh.traced_node_count(), bvh.width());
}
