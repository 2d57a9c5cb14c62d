#include "mapdiff/methods/ndt_l2.hpp"

#include <Eigen/LU>
#include <cmath>
#include <limits>

namespace mapdiff::ndt_l2 {

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"voxel_size_m", &Config::voxel_size_m, "m", "edge length of the NDT cells"},
        {"min_points", &Config::min_points, "points", "points a cell needs for a Gaussian"},
        {"min_eigen_ratio", &Config::min_eigen_ratio, "",
         "covariance eigenvalues are raised to at least this fraction of the largest"},
        {"threshold", &Config::threshold, "",
         "a voxel is changed when the normalised L2 distance of its cells exceeds this"},
        {"removed", &Config::removed, "", "also report reference points that disappeared"},
    };
    return table;
}

std::string validate(const Config& c) {
    if (std::string p =
            ndt::validate_cell_settings(c.voxel_size_m, c.min_points, c.min_eigen_ratio);
        !p.empty())
        return p;
    if (!(c.threshold > 0 && c.threshold < 1)) return "threshold must be in (0, 1)";
    return {};
}

Expected<Model> build(const PointCloud& reference, const Config& c, const RunContext& ctx) {
    return ndt::build_map(reference, c.voxel_size_m, c.min_points, c.min_eigen_ratio, false,
                          ctx.threads);
}

double l2_distance(const NdtCell& a, const NdtCell& b) {
    const Eigen::Matrix3d sa = a.inverse.inverse();  // the regularised covariances
    const Eigen::Matrix3d sb = b.inverse.inverse();
    const Eigen::Matrix3d s = sa + sb;
    const Eigen::Vector3d delta = a.mean - b.mean;
    const double cross =
        std::exp(-0.5 * delta.dot(s.ldlt().solve(delta))) / std::sqrt(s.determinant());
    const double self =
        1.0 / std::sqrt((2.0 * sa).determinant()) + 1.0 / std::sqrt((2.0 * sb).determinant());
    return std::clamp(1.0 - 2.0 * cross / self, 0.0, 1.0);
}

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext&) {
    ChangeResult result;
    const auto min_n = static_cast<std::uint32_t>(model.min_points);
    Stopwatch voxel_clock;
    const ndt::ScanCells sc =
        ndt::voxelise(scan, model.voxel_size_m, model.min_points, model.min_eigen_ratio);
    result.timings.push_back({"voxelise", voxel_clock.ms()});

    Stopwatch appear_clock;
    std::vector<float> voxel_score(sc.cells.size(), 0.0f);  // 0: not judged or equal
    for (std::size_t v = 0; v < sc.cells.size(); ++v) {
        const NdtCell& s = sc.cells.cells()[v];
        if (s.count < min_n) continue;
        const NdtCell* m = model.cells.find(sc.cells.keys()[v]);
        voxel_score[v] = m ? static_cast<float>(l2_distance(s, *m)) : 1.0f;
    }
    const auto threshold = static_cast<float>(config.threshold);
    result.scan_score.resize(scan.size());
    result.scan_change.resize(scan.size());
    for (std::size_t i = 0; i < scan.size(); ++i) {
        const std::int32_t v = sc.point_voxel[i];
        result.scan_score[i] = v < 0 ? std::numeric_limits<float>::quiet_NaN() : voxel_score[v];
        result.scan_change[i] = v >= 0 && voxel_score[v] > threshold;
    }
    result.timings.push_back({"appeared", appear_clock.ms()});
    if (!config.removed) return result;

    Stopwatch removed_clock;
    std::vector<float> cell_score(model.cells.size(), 0.0f);
    std::vector<std::uint8_t> cell_observed(model.cells.size(), 0);
    for (std::size_t c = 0; c < model.cells.size(); ++c) {
        const VoxelKey& key = model.cells.keys()[c];
        if (!ndt::observed(sc, key)) continue;
        const NdtCell* s = sc.cells.find(key);
        if (s && s->count < min_n) continue;  // a few points: not judged
        cell_observed[c] = 1;
        cell_score[c] = s ? static_cast<float>(l2_distance(*s, model.cells.cells()[c])) : 1.0f;
    }
    const std::size_t n = model.point_voxel.size();
    result.reference_change.assign(n, 0);
    result.reference_observed.assign(n, 0);
    result.reference_score.assign(n, 0.0f);
    for (std::size_t i = 0; i < n; ++i) {
        const std::int32_t v = model.point_voxel[i];
        if (v < 0) {
            result.reference_score[i] = std::numeric_limits<float>::quiet_NaN();
            continue;
        }
        result.reference_observed[i] = cell_observed[v];
        result.reference_score[i] = cell_score[v];
        result.reference_change[i] = cell_score[v] > threshold;
    }
    result.timings.push_back({"removed", removed_clock.ms()});
    return result;
}

}  // namespace mapdiff::ndt_l2
