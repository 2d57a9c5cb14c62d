#include "mapdiff/methods/ndt_sdp.hpp"

#include <array>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/voxel_counts.hpp"

namespace mapdiff::ndt_sdp {

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"voxel_size_m", &Config::voxel_size_m, "m", "edge length of the NDT cells"},
        {"min_points", &Config::min_points, "points", "points a cell needs for a Gaussian"},
        {"min_eigen_ratio", &Config::min_eigen_ratio, "",
         "covariance eigenvalues are raised to at least this fraction of the largest"},
        {"probability", &Config::probability, "",
         "chi2 (F of chi-square, 3 dof, of d2) or paper (1 - exp(-d2/2))"},
        {"threshold", &Config::threshold, "",
         "a point is changed when its spatial difference probability exceeds this"},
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
    if (c.probability != "chi2" && c.probability != "paper")
        return "probability must be chi2 or paper";
    return {};
}

Expected<Model> build(const PointCloud& reference, const Config& c, const RunContext& ctx) {
    return ndt::build_map(reference, c.voxel_size_m, c.min_points, c.min_eigen_ratio, false,
                          ctx.threads);
}

namespace {

// A reference Gaussian in float, with 1 / largest eigenvalue for the bound
// d2 >= |x - mu|^2 / lambda_max, which skips most of the 27 candidates.
struct Gaussian {
    Eigen::Vector3f mean;
    Eigen::Matrix3f inverse;
    float inv_largest;
};

template <class T>
T chi_square3_cdf_of(T x) {
    if (!(x > 0)) return T(0);
    if (std::isinf(x)) return T(1);
    return std::erf(std::sqrt(x / 2)) - std::sqrt(2 * x / std::numbers::pi_v<T>) * std::exp(-x / 2);
}

Gaussian to_gaussian(const NdtCell& c) {
    const double largest = std::max(c.eigenvalues(2), 1e-12);
    return {c.mean.cast<float>(), c.inverse.cast<float>(), static_cast<float>(1.0 / largest)};
}

// The cells that may explain the points of one query voxel: those of the 27 voxels around it
// with enough points, the voxel's own first (it usually gives the minimum, so the bound prunes
// the rest). Indices into the map's cells.
struct Candidates {
    std::array<std::uint32_t, 27> cell;
    std::uint8_t count = 0;
};

Candidates gather(const VoxelMap<NdtCell>& cells, const VoxelKey& key, std::uint32_t min_points) {
    Candidates out;
    for (const VoxelKey& d : neighbourhood27()) {
        const std::int64_t c = cells.index_of(key + d);
        if (c >= 0 && cells.cells()[c].count >= min_points)
            out.cell[out.count++] = static_cast<std::uint32_t>(c);
    }
    return out;
}

float min_mahalanobis_sq(const std::vector<Gaussian>& gaussians,
                         const Candidates& candidates,
                         const Eigen::Vector3f& x) {
    float best = std::numeric_limits<float>::infinity();
    for (std::uint8_t k = 0; k < candidates.count; ++k) {
        const Gaussian& g = gaussians[candidates.cell[k]];
        const Eigen::Vector3f d = x - g.mean;
        if (d.squaredNorm() * g.inv_largest >= best) continue;
        best = std::min(best, d.dot(g.inverse * d));
    }
    return best;
}

}  // namespace

double chi_square3_cdf(double x) {
    return chi_square3_cdf_of(x);
}

float chi_square3_cdf_float(float x) {
    return chi_square3_cdf_of(x);
}

std::vector<float> difference_probability(const VoxelMap<NdtCell>& cells,
                                          const std::vector<Eigen::Vector3f>& queries,
                                          int min_points,
                                          bool chi_square,
                                          int threads) {
    const auto min_n = static_cast<std::uint32_t>(min_points);
    std::vector<Gaussian> gaussians(cells.size());
    parallel_for_chunks(cells.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t c = begin; c < end; ++c) gaussians[c] = to_gaussian(cells.cells()[c]);
    });
    // The queries grouped by voxel, so that each voxel's 27 neighbours are looked up once,
    // whatever the order of the points.
    const VoxelCounts voxels = VoxelCounts::of(queries, cells.voxel_size_m(), threads);
    std::vector<Candidates> candidates(voxels.size());
    parallel_for_chunks(voxels.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t v = begin; v < end; ++v)
            candidates[v] = gather(cells, voxels.keys()[v], min_n);
    });
    std::vector<float> p(queries.size());
    parallel_for_chunks(queries.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
            const std::int32_t v = voxels.point_voxel()[i];
            if (v < 0) {
                p[i] = std::numeric_limits<float>::quiet_NaN();
                continue;
            }
            // See the header; both give 1 with no cell (d2 = inf).
            const float d2 = min_mahalanobis_sq(gaussians, candidates[v], queries[i]);
            // Float is ample for a score and several times cheaper than erf/exp in double.
            p[i] = chi_square ? chi_square3_cdf_of(d2) : 1.0f - std::exp(-0.5f * d2);
        }
    });
    return p;
}

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx) {
    ChangeResult result;
    const auto threshold = static_cast<float>(config.threshold);
    const bool chi = config.probability == "chi2";
    Stopwatch appear_clock;
    result.scan_score =
        difference_probability(model.cells, scan.points, model.min_points, chi, ctx.threads);
    result.scan_change.resize(scan.size());
    for (std::size_t i = 0; i < scan.size(); ++i)
        result.scan_change[i] = result.scan_score[i] > threshold;  // false for NaN
    result.timings.push_back({"appeared", appear_clock.ms()});
    if (!config.removed) return result;

    Stopwatch removed_clock;
    // Roles swapped: the scan's Gaussians explain the reference points.
    const ndt::ScanCells scan_cells =
        ndt::voxelise(scan, model.voxel_size_m, model.min_points, model.min_eigen_ratio);
    const std::size_t cells = model.cells.size();
    std::vector<std::uint8_t> cell_observed(cells);
    std::vector<Eigen::Vector3f> means(cells);
    for (std::size_t c = 0; c < cells; ++c) {
        cell_observed[c] = ndt::observed(scan_cells, model.cells.keys()[c]);
        means[c] = model.cells.cells()[c].mean.cast<float>();
    }
    const std::vector<float> cell_p =
        difference_probability(scan_cells.cells, means, model.min_points, chi, ctx.threads);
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
        result.reference_score[i] = cell_observed[v] ? cell_p[v] : 0.0f;
        result.reference_change[i] = cell_observed[v] && cell_p[v] > threshold;
    }
    result.timings.push_back({"removed", removed_clock.ms()});
    return result;
}

}  // namespace mapdiff::ndt_sdp
