#include "mapdiff/methods/xor.hpp"

#include <cmath>
#include <limits>

namespace mapdiff::xor_ {

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"voxel_size_m", &Config::voxel_size_m, "m", "edge length of the cubic voxels"},
        {"min_points", &Config::min_points, "points", "points a voxel needs to count as occupied"},
        {"observed_radius_m", &Config::observed_radius_m, "m",
         "reference voxels within about this distance of scan points count as observed"},
        {"removed", &Config::removed, "", "also report reference points that disappeared"},
    };
    return table;
}

std::string validate(const Config& c) {
    if (!(c.voxel_size_m > 0)) return "voxel_size_m must be > 0";
    if (c.min_points < 1) return "min_points must be >= 1";
    if (!(c.observed_radius_m >= c.voxel_size_m))
        return "observed_radius_m must be >= voxel_size_m";
    return {};
}

namespace {

// Point counts per voxel, and each point's voxel index.
bool occupied(const VoxelCounts& grid, const VoxelKey& key, std::uint32_t min_points) {
    return grid.count(key) >= min_points;
}

// 0: the voxel itself is occupied in `other`; 0.5: only a neighbour is (overlap mode); 1: neither.
float mismatch(const VoxelCounts& other,
               const VoxelKey& key,
               std::uint32_t min_points,
               bool overlap) {
    if (occupied(other, key, min_points)) return 0.0f;
    if (overlap)
        for (const VoxelKey& d : neighbourhood27())
            if (occupied(other, key + d, min_points)) return 0.5f;
    return 1.0f;
}

// Coarse cells of side observed_radius_m that hold scan points, dilated by one cell: one lookup
// per reference voxel answers "is a scan point within about that radius".
VoxelMap<std::uint8_t> observed_cells(const PointCloud& scan,
                                      double observed_radius_m,
                                      int threads) {
    const VoxelCounts cells = VoxelCounts::of(scan.points, observed_radius_m, threads);
    VoxelMap<std::uint8_t> dilated(observed_radius_m);
    for (const VoxelKey& key : cells.keys())
        for (const VoxelKey& d : neighbourhood27()) dilated[key + d] = 1;
    return dilated;
}

}  // namespace

Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx) {
    Model model;
    model.occupancy = VoxelCounts::of(reference.points, config.voxel_size_m, ctx.threads);
    return model;
}

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx) {
    const auto min_points = static_cast<std::uint32_t>(config.min_points);
    const float changed_at = 1.0f;  // xor: own voxel empty; overlap: all 27 empty
    ChangeResult result;

    Stopwatch voxel_clock;
    const VoxelCounts scan_grid =
        VoxelCounts::of(scan.points, model.occupancy.voxel_size_m(), ctx.threads);
    const std::vector<std::int32_t>& scan_voxel = scan_grid.point_voxel();
    result.timings.push_back({"voxelise", voxel_clock.ms()});

    Stopwatch appear_clock;
    std::vector<float> voxel_score(scan_grid.size());
    for (std::size_t v = 0; v < scan_grid.size(); ++v)
        voxel_score[v] =
            scan_grid.counts()[v] < min_points
                ? 0.0f
                : mismatch(model.occupancy, scan_grid.keys()[v], min_points, config.overlap);
    result.scan_score.resize(scan.size());
    result.scan_change.resize(scan.size());
    for (std::size_t i = 0; i < scan.size(); ++i) {
        const std::int32_t v = scan_voxel[i];
        result.scan_score[i] = v < 0 ? std::numeric_limits<float>::quiet_NaN() : voxel_score[v];
        result.scan_change[i] = v >= 0 && voxel_score[v] >= changed_at;
    }
    result.timings.push_back({"appeared", appear_clock.ms()});
    if (!config.removed) return result;

    Stopwatch removed_clock;
    const auto& ref = model.occupancy;
    const VoxelMap<std::uint8_t> observed =
        observed_cells(scan, config.observed_radius_m, ctx.threads);
    std::vector<float> ref_score(ref.size(), 0.0f);
    std::vector<std::uint8_t> ref_observed(ref.size(), 0);
    for (std::size_t v = 0; v < ref.size(); ++v) {
        if (ref.counts()[v] < min_points) continue;
        const VoxelKey key = ref.keys()[v];
        const float s = mismatch(scan_grid, key, min_points, config.overlap);
        ref_observed[v] = s == 0.0f || observed.contains(observed.key_of(voxel_center(
                                           key, static_cast<float>(ref.voxel_size_m()))));
        ref_score[v] = ref_observed[v] ? s : 0.0f;
    }
    const std::size_t n = ref.point_voxel().size();
    result.reference_change.resize(n);
    result.reference_score.resize(n);
    result.reference_observed.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        const std::int32_t v = ref.point_voxel()[i];
        if (v < 0) {
            result.reference_score[i] = std::numeric_limits<float>::quiet_NaN();
            continue;
        }
        result.reference_observed[i] = ref_observed[v];
        result.reference_score[i] = ref_score[v];
        result.reference_change[i] = ref_score[v] >= changed_at;
    }
    result.timings.push_back({"removed", removed_clock.ms()});
    return result;
}

}  // namespace mapdiff::xor_
