#include "mapdiff/methods/c2c.hpp"

#include <cmath>
#include <limits>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff::c2c {

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"threshold_m", &Config::threshold_m, "m",
         "a point is changed when its nearest neighbour in the other cloud is farther than this"},
        {"max_distance_m", &Config::max_distance_m, "m",
         "search radius: scores are exact distances below it and clipped to it above"},
        {"observed_radius_m", &Config::observed_radius_m, "m",
         "a reference point counts as observed when a scan point lies within this distance"},
        {"removed", &Config::removed, "", "also report reference points that disappeared"},
    };
    return table;
}

std::string validate(const Config& c) {
    if (!(c.threshold_m > 0)) return "threshold_m must be > 0";
    if (!(c.max_distance_m >= c.threshold_m)) return "max_distance_m must be >= threshold_m";
    if (!(c.observed_radius_m >= c.threshold_m))
        return "observed_radius_m must be >= threshold_m (else nothing can be reported gone)";
    return {};
}

Expected<Model> build(const PointCloud& reference, const Config&, const RunContext& ctx) {
    Model model;
    model.points = reference.points;
    model.tree = std::make_unique<KdTree>(model.points, 16, ctx.threads);
    return model;
}

namespace {

// Nearest-neighbour distance from each query point to `tree`, clipped to max_distance; NaN for
// non-finite queries. Bounding the search radius is what makes this faster than exact distances.
std::vector<float> clipped_distances(const KdTree& tree,
                                     std::span<const Eigen::Vector3f> queries,
                                     float max_distance,
                                     int threads) {
    std::vector<Neighbor> nearest(queries.size());
    tree.nearest_all(queries, max_distance, nearest, threads);
    std::vector<float> dist(queries.size());
    for (std::size_t i = 0; i < queries.size(); ++i)
        dist[i] = !is_finite(queries[i]) ? std::numeric_limits<float>::quiet_NaN()
                  : nearest[i].index < 0 ? max_distance
                                         : std::sqrt(nearest[i].distance_sq);
    return dist;
}

}  // namespace

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx) {
    ChangeResult result;
    const auto threshold = static_cast<float>(config.threshold_m);

    Stopwatch appear_clock;
    result.scan_score = clipped_distances(*model.tree, scan.points,
                                          static_cast<float>(config.max_distance_m), ctx.threads);
    result.scan_change.resize(scan.size());
    for (std::size_t i = 0; i < scan.size(); ++i)
        result.scan_change[i] = result.scan_score[i] > threshold;  // false for NaN
    result.timings.push_back({"appeared", appear_clock.ms()});
    if (!config.removed) return result;

    Stopwatch removed_clock;
    const KdTree scan_tree(scan.points, 16, ctx.threads);
    const auto search =
        static_cast<float>(std::max(config.max_distance_m, config.observed_radius_m));
    std::vector<float> dist = clipped_distances(scan_tree, model.points, search, ctx.threads);
    const auto observed_radius = static_cast<float>(config.observed_radius_m);
    const auto max_distance = static_cast<float>(config.max_distance_m);
    result.reference_change.resize(dist.size());
    result.reference_observed.resize(dist.size());
    result.reference_score.resize(dist.size());
    for (std::size_t i = 0; i < dist.size(); ++i) {
        const bool observed = dist[i] <= observed_radius;  // false for NaN points
        result.reference_observed[i] = observed;
        result.reference_change[i] = observed && dist[i] > threshold;
        // No evidence either way where the scan did not look: score 0, not the clipped maximum.
        result.reference_score[i] = observed ? std::min(dist[i], max_distance) : 0.0f;
    }
    result.timings.push_back({"removed", removed_clock.ms()});
    return result;
}

}  // namespace mapdiff::c2c
