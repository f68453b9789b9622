#include "bvhlab/query_build.h"

#include <string>
#include <vector>

#include "bvhlab/errors.h"

namespace bvhlab {

namespace {

// What a candidate's build reported, told again to the caller's observer if it is kept.
struct Recorder final : BuildObserver {
    std::vector<NodeInfo> nodes;
    void on_node(const NodeInfo& n) override { nodes.push_back(n); }
};

}  // namespace

QueryTree build_for_query(const Mesh& mesh, const BuildParams& params, Mode query, const InfluenceArea& area,
                          const Visibility& visibility, int threads, BuildObserver* observer,
                          std::optional<std::span<const std::uint32_t>> subset) {
    if (params.heuristic != Heuristic::pah)
        throw ParameterError(std::string("a tree built for a query takes the area's P and P_reach: it needs heuristic "
                                         "'pah', got '") + kHeuristicNames[std::size_t(params.heuristic)] + "'");
    if (query == Mode::all)
        throw ParameterError("a tree built for a query is for closest or any hits: all hits take the area's P");
    const BoxProbabilityFunction reach = [&](std::span<const Aabb> boxes, std::span<double> out) {
        for (std::size_t b = 0; b < boxes.size(); ++b) out[b] = visibility.reach(boxes[b]);
    };
    QueryTree best;
    Recorder best_record;
    for (const QueryCandidate candidate : {QueryCandidate::reach, QueryCandidate::pah, QueryCandidate::sah}) {
        BuildParams p = params;
        p.heuristic = candidate == QueryCandidate::reach ? Heuristic::custom
                      : candidate == QueryCandidate::pah ? Heuristic::pah
                                                         : Heuristic::sah;
        Recorder record;
        auto tree = std::make_unique<TriangleBvh>(mesh, p, threads, &area, observer ? &record : nullptr, subset,
                                                  candidate == QueryCandidate::reach ? &reach : nullptr);
        const double cost = visibility.traced_cost(*tree, query, params.costs, threads);
        best.choice.predicted[std::size_t(candidate)] = cost;
        if (!best.tree || cost < best.choice.predicted[std::size_t(best.choice.kept)]) {
            best.tree = std::move(tree);
            best.choice.kept = candidate;
            best_record = std::move(record);
        }
    }
    if (observer) {
        for (const NodeInfo& n : best_record.nodes) observer->on_node(n);
        observer->on_finish(best.tree->bvh());
    }
    return best;
}

}  // namespace bvhlab
