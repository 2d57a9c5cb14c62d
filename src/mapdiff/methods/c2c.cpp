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
        {"exact_scores", &Config::exact_scores, "",
         "exact distances below the threshold too (slower; false gives an upper bound there)"},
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

namespace {

CellWitness make_witness(std::span<const Eigen::Vector3f> points,
                         const Config& config,
                         int threads) {
    CellWitness w;
    if (config.exact_scores) return w;
    w.cells = VoxelCounts::of(points, config.threshold_m / std::sqrt(3.0), threads);
    w.first_point.assign(w.cells.size(), std::numeric_limits<std::uint32_t>::max());
    const auto& voxel = w.cells.point_voxel();
    for (std::size_t i = voxel.size(); i-- > 0;)  // backwards: the first point wins
        if (voxel[i] >= 0)
            w.first_point[static_cast<std::size_t>(voxel[i])] = static_cast<std::uint32_t>(i);
    return w;
}

}  // namespace

Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx) {
    Model model;
    model.points = reference.points;
    model.tree = std::make_unique<KdTree>(model.points, 64, ctx.threads);
    model.witness = make_witness(model.points, config, ctx.threads);
    return model;
}

namespace {

// Nearest-neighbour distance from each query point to `tree`, clipped to max_distance; NaN for
// non-finite queries. Bounding the search radius is what makes this faster than exact distances.
// Queries settled by a witness in their own cell get the distance to it; the others go to the
// tree, in one batch.
std::vector<float> clipped_distances(const KdTree& tree,
                                     std::span<const Eigen::Vector3f> points,
                                     const CellWitness& witness,
                                     std::span<const Eigen::Vector3f> queries,
                                     float max_distance,
                                     int threads) {
    std::vector<float> dist(queries.size(), std::numeric_limits<float>::quiet_NaN());
    std::vector<std::uint8_t> settled(queries.size(), 0);
    const auto inv_cell = static_cast<float>(1.0 / witness.cells.voxel_size_m());
    if (witness.cells.size() > 0)
        parallel_for_chunks(queries.size(), threads, [&](std::size_t begin, std::size_t end) {
            for (std::size_t i = begin; i < end; ++i) {
                if (!is_finite(queries[i])) continue;
                const std::int64_t v = witness.cells.index_of(voxel_key(queries[i], inv_cell));
                if (v < 0) continue;
                dist[i] =
                    (points[witness.first_point[static_cast<std::size_t>(v)]] - queries[i]).norm();
                settled[i] = 1;
            }
        });
    std::vector<Eigen::Vector3f> rest;
    std::vector<std::size_t> rest_index;
    for (std::size_t i = 0; i < queries.size(); ++i)
        if (!settled[i] && is_finite(queries[i])) {
            rest.push_back(queries[i]);
            rest_index.push_back(i);
        }
    std::vector<Neighbor> nearest(rest.size());
    tree.nearest_all(rest, max_distance, nearest, threads);
    for (std::size_t k = 0; k < rest.size(); ++k)
        dist[rest_index[k]] =
            nearest[k].index < 0 ? max_distance : std::sqrt(nearest[k].distance_sq);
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
    result.scan_score = clipped_distances(*model.tree, model.points, model.witness, scan.points,
                                          static_cast<float>(config.max_distance_m), ctx.threads);
    result.scan_change.resize(scan.size());
    for (std::size_t i = 0; i < scan.size(); ++i)
        result.scan_change[i] = result.scan_score[i] > threshold;  // false for NaN
    result.timings.push_back({"appeared", appear_clock.ms()});
    if (!config.removed) return result;

    Stopwatch removed_clock;
    const KdTree scan_tree(scan.points, 16, ctx.threads);
    const CellWitness scan_witness = make_witness(scan.points, config, ctx.threads);
    const auto search =
        static_cast<float>(std::max(config.max_distance_m, config.observed_radius_m));
    std::vector<float> dist =
        clipped_distances(scan_tree, scan.points, scan_witness, model.points, search, ctx.threads);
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
