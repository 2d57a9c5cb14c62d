#include "mapdiff/methods/ndt_class.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <optional>

namespace mapdiff::ndt_class {

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"voxel_size_m", &Config::voxel_size_m, "m", "edge length of the ND voxels"},
        {"min_points", &Config::min_points, "points", "points a voxel needs for a shape"},
        {"min_eigen_ratio", &Config::min_eigen_ratio, "",
         "covariance eigenvalues are raised to at least this fraction of the largest"},
        {"line_ratio", &Config::line_ratio, "", "line when l2 < line_ratio * l3"},
        {"sheet_ratio", &Config::sheet_ratio, "", "sheet when l1 < sheet_ratio * l2 (not a line)"},
        {"normal_threshold", &Config::normal_threshold, "",
         "sheets match when |n_map . n_scan| >= this (0.5: 60 degrees)"},
        {"direction_threshold", &Config::direction_threshold, "",
         "lines match when |v_map . v_scan| >= this (0.5: 60 degrees)"},
        {"sheet_tolerance_m", &Config::sheet_tolerance_m, "m",
         "a scan line or sphere matches a map sheet when its points' spread along the sheet's "
         "normal is at most this (a partial view of the sheet; 0: off, the paper's test)"},
        {"sheet_thickness_m", &Config::sheet_thickness_m, "m",
         "a scan sheet whose spread along the map sheet's normal exceeds the map sheet's "
         "thickness by more than this is a change (a small object on it; 0: off, the paper's "
         "test)"},
        {"range_sigma_per_m2", &Config::range_sigma_per_m2, "1/m",
         "the scan's range noise, sigma = this * range^2 (a stereo camera: disparity sigma / "
         "(focal px * baseline m)); the partial-view and thick-sheet tests discount it along the "
         "ray (0: none)"},
        {"overlap", &Config::overlap, "", "match against the 27 overlapping map voxels"},
        {"voting", &Config::voting, "", "vote over a scan sequence (mapdiff sequence)"},
        {"vote_sigma_m", &Config::vote_sigma_m, "m", "sigma of the Gaussian vote weights"},
        {"vote_threshold", &Config::vote_threshold, "votes",
         "a voxel is changed where its accumulated votes reach this"},
        {"removed", &Config::removed, "", "also report reference points that disappeared"},
    };
    return table;
}

std::string validate(const Config& c) {
    if (std::string p =
            ndt::validate_cell_settings(c.voxel_size_m, c.min_points, c.min_eigen_ratio);
        !p.empty())
        return p;
    if (!(c.line_ratio > 0 && c.line_ratio < 1)) return "line_ratio must be in (0, 1)";
    if (!(c.sheet_ratio > 0 && c.sheet_ratio < 1)) return "sheet_ratio must be in (0, 1)";
    if (!(c.normal_threshold >= 0 && c.normal_threshold <= 1))
        return "normal_threshold must be in [0, 1]";
    if (!(c.direction_threshold >= 0 && c.direction_threshold <= 1))
        return "direction_threshold must be in [0, 1]";
    if (!(c.sheet_tolerance_m >= 0)) return "sheet_tolerance_m must be >= 0";
    if (!(c.sheet_thickness_m >= 0)) return "sheet_thickness_m must be >= 0";
    if (!(c.range_sigma_per_m2 >= 0)) return "range_sigma_per_m2 must be >= 0";
    if (!(c.vote_sigma_m > 0)) return "vote_sigma_m must be > 0";
    if (!(c.vote_threshold > 0)) return "vote_threshold must be > 0";
    return {};
}

Expected<Model> build(const PointCloud& reference, const Config& c, const RunContext& ctx) {
    auto model = ndt::build_map(reference, c.voxel_size_m, c.min_points, c.min_eigen_ratio,
                                c.overlap, ctx.threads);
    if (model.cells.size() == 0)
        ctx.note(
            "ndt-class: no reference voxel holds min_points points at this voxel_size_m: "
            "nothing can be judged (the points are too sparse for the voxel size)");
    return model;
}

Shape classify(const NdtCell& cell, int min_points, const Config& c) {
    if (cell.count < static_cast<std::uint32_t>(min_points)) return Shape::Empty;
    const Eigen::Vector3d& l = cell.eigenvalues;  // ascending
    if (l(1) < c.line_ratio * l(2)) return Shape::Line;
    if (l(0) < c.sheet_ratio * l(1)) return Shape::Sheet;
    return Shape::Sphere;
}

double spread_along(const NdtCell& cell, const Eigen::Vector3d& n, const Eigen::Vector3d& noise) {
    // n^T Sigma n from the eigen decomposition: sum_i l_i (v_i . n)^2.
    const Eigen::Vector3d proj = cell.eigenvectors.transpose() * n;
    const double along_ray = noise.dot(n);
    return std::sqrt(
        std::max(0.0, cell.eigenvalues.dot(proj.cwiseProduct(proj)) - along_ray * along_ray));
}

double thickness(const NdtCell& cell) {
    return std::sqrt(std::max(0.0, cell.eigenvalues(0)));
}

bool contained_in(const NdtCell& a,
                  const NdtCell& b,
                  double tolerance_m,
                  const Eigen::Vector3d& noise) {
    // In standard deviations, sqrt(u^T Sigma_a u) <= sqrt(u^T Sigma_b u) + tolerance, along the
    // principal directions of the excess Sigma_a - Sigma_b (the worst one among them): a
    // tolerance on variances would be outgrown by the sampling error of a full voxel's extent.
    const Eigen::Matrix3d excess = a.covariance - noise * noise.transpose() - b.covariance;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
    eig.computeDirect(excess, Eigen::ComputeEigenvectors);
    for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d u = eig.eigenvectors().col(i);
        if (spread_along(a, u, noise) > spread_along(b, u) + tolerance_m) return false;
    }
    return true;
}

float dissimilarity(const NdtCell& a,
                    Shape sa,
                    const NdtCell& b,
                    Shape sb,
                    const Config& c,
                    const Eigen::Vector3d& noise,
                    bool containment) {
    if (sa != sb && sa != Shape::Empty && sb != Shape::Empty && c.sheet_tolerance_m > 0) {
        // A partial view: of a sheet, lying flat in its plane; of a sphere or line, inside it.
        if (sb == Shape::Sheet
                ? spread_along(a, b.eigenvectors.col(0), noise) <= c.sheet_tolerance_m
                : containment && contained_in(a, b, c.sheet_tolerance_m, noise))
            return 0.0f;
    }
    if (sa != sb) return 1.0f;
    if (sa == Shape::Sheet && c.sheet_thickness_m > 0 &&
        spread_along(a, b.eigenvectors.col(0), noise) > thickness(b) + c.sheet_thickness_m)
        return 1.0f;
    if (sa == Shape::Sheet || sa == Shape::Line) {
        const int col = sa == Shape::Sheet ? 0 : 2;  // normal (l1) or direction (l3), eqs. 4-5
        const double cos = std::abs(a.eigenvectors.col(col).dot(b.eigenvectors.col(col)));
        const double t = sa == Shape::Sheet ? c.normal_threshold : c.direction_threshold;
        return cos >= t ? 0.0f : static_cast<float>(1.0 - cos);
    }
    return 0.0f;
}

namespace {

// Least dissimilarity of `cell` to the map voxels at the given half-grid or base keys.
float best_match(const Model& model,
                 const NdtCell& cell,
                 Shape shape,
                 const VoxelKey& centre,
                 bool overlap,
                 const Config& c,
                 const Eigen::Vector3d& noise,
                 bool containment) {
    static const NdtCell empty;
    float best = 1.0f;
    const std::size_t n = overlap ? 27 : 1;
    for (std::size_t i = 0; i < n && best > 0.0f; ++i) {
        const NdtCell* m = model.cells.find(centre + neighbourhood27()[i]);
        const NdtCell& mc = m ? *m : empty;
        best = std::min(best, dissimilarity(cell, shape, mc, classify(mc, model.min_points, c), c,
                                            noise, containment));
    }
    return best;
}

// The range-noise vector sigma(r) d of a scan cell seen from `sensor` (zero without a model).
Eigen::Vector3d range_noise(const NdtCell& cell,
                            const std::optional<Eigen::Vector3d>& sensor,
                            double sigma_per_m2) {
    if (!sensor || sigma_per_m2 <= 0) return Eigen::Vector3d::Zero();
    const Eigen::Vector3d ray = cell.mean - *sensor;
    const double r = ray.norm();
    return r > 0 ? Eigen::Vector3d(sigma_per_m2 * r * ray) : Eigen::Vector3d::Zero();
}

}  // namespace

Expected<VoxelChanges> compare(const Model& model, const PointCloud& scan, const Config& c) {
    if (c.overlap && !model.overlapped)
        return make_error("ndt-class: the model was built without overlap (set overlap=false)");
    const bool overlap = c.overlap && model.overlapped;
    VoxelChanges out;
    out.scan = ndt::voxelise(scan, model.voxel_size_m, model.min_points, model.min_eigen_ratio);
    const auto& cells = out.scan.cells;
    out.scan_changed.assign(cells.size(), 0);
    out.scan_score.assign(cells.size(), 0.0f);
    std::vector<Shape> scan_shape(cells.size());
    std::optional<Eigen::Vector3d> sensor;
    if (scan.sensor_pose) sensor = sensor_position(scan).cast<double>();
    for (std::size_t v = 0; v < cells.size(); ++v) {
        const NdtCell& cell = cells.cells()[v];
        scan_shape[v] = classify(cell, model.min_points, c);
        if (scan_shape[v] == Shape::Empty) continue;  // too few points: not judged
        out.scan_score[v] =
            best_match(model, cell, scan_shape[v], ndt::map_key(model, cells.keys()[v]), overlap, c,
                       range_noise(cell, sensor, c.range_sigma_per_m2), true);
        out.scan_changed[v] = out.scan_score[v] > 0.0f;
    }
    if (!c.removed) return out;

    out.map_gone.assign(model.cells.size(), 0);
    out.map_observed.assign(model.cells.size(), 0);
    for (std::size_t m = 0; m < model.cells.size(); ++m) {
        const VoxelKey& mkey = model.cells.keys()[m];
        if (!ndt::on_base_grid(model, mkey)) continue;
        const NdtCell& mc = model.cells.cells()[m];
        const Shape ms = classify(mc, model.min_points, c);
        const VoxelKey base = ndt::base_key(model, mkey);
        if (!ndt::observed(out.scan, base)) continue;
        const std::int64_t v = cells.index_of(base);
        if (v >= 0 && scan_shape[v] == Shape::Empty) continue;  // too few scan points
        out.map_observed[m] = 1;
        if (v < 0) {
            out.map_gone[m] = 1;
            continue;
        }
        // Seeing less than the map voxel held is what a removal looks like, so the containment
        // rule (a scan cell inside a map sphere or line is a partial view) does not clear it.
        const NdtCell& sc = cells.cells()[v];
        const Eigen::Vector3d noise = range_noise(sc, sensor, c.range_sigma_per_m2);
        out.map_gone[m] =
            dissimilarity(sc, scan_shape[v], mc, ms, c, noise, false) > 0 &&
            (out.scan_changed[v] || best_match(model, sc, scan_shape[v], ndt::map_key(model, base),
                                               overlap, c, noise, false) > 0.0f);
    }
    return out;
}

void cast_votes(VoxelMap<float>& votes, const std::vector<VoxelKey>& changed, double sigma_m) {
    const double s = votes.voxel_size_m();
    for (const VoxelKey& d : neighbourhood27()) {
        // |p - c|^2 for the voxel d away: centres lie on the grid, so it is |d|^2 s^2.
        const double r2 = (d.x * d.x + d.y * d.y + d.z * d.z) * s * s;
        const auto w = static_cast<float>(std::exp(-r2 / (2 * sigma_m * sigma_m)));
        for (const VoxelKey& k : changed) votes[k + d] += w;
    }
}

void vote(VoteGrid& grid, const Model& model, const VoxelChanges& changes) {
    std::vector<VoxelKey> appeared, gone;
    for (std::size_t v = 0; v < changes.scan_changed.size(); ++v)
        if (changes.scan_changed[v]) appeared.push_back(changes.scan.cells.keys()[v]);
    for (std::size_t m = 0; m < changes.map_gone.size(); ++m)
        if (changes.map_gone[m]) gone.push_back(ndt::base_key(model, model.cells.keys()[m]));
    cast_votes(grid.appeared, appeared, grid.sigma_m);
    cast_votes(grid.gone, gone, grid.sigma_m);
    ++grid.scans;
}

namespace {
bool passes(const VoxelMap<float>* votes, const VoxelKey& key, double threshold) {
    if (!votes) return true;
    const float* v = votes->find(key);
    return v && *v >= threshold;
}
}  // namespace

ChangeResult to_result(const Model& model,
                       const VoxelChanges& ch,
                       const Config& c,
                       const VoteGrid* votes) {
    ChangeResult r;
    const std::size_t n = ch.scan.point_voxel.size();
    std::vector<std::uint8_t> changed = ch.scan_changed;
    for (std::size_t v = 0; v < changed.size(); ++v)
        changed[v] = changed[v] && passes(votes ? &votes->appeared : nullptr,
                                          ch.scan.cells.keys()[v], c.vote_threshold);
    r.scan_change.resize(n);
    r.scan_score.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        const std::int32_t v = ch.scan.point_voxel[i];
        r.scan_score[i] = v < 0 ? std::numeric_limits<float>::quiet_NaN() : ch.scan_score[v];
        r.scan_change[i] = v >= 0 && changed[v];
    }
    // With removed set, the reference side is there even when no map voxel could be judged
    // (all of it unobserved): "nothing seen" is an answer, a missing side is not.
    if (!c.removed) return r;
    const std::size_t m = model.point_voxel.size();
    r.reference_change.assign(m, 0);
    r.reference_observed.assign(m, 0);
    r.reference_score.assign(m, 0.0f);
    std::vector<std::uint8_t> gone = ch.map_gone;
    for (std::size_t k = 0; k < gone.size(); ++k)
        gone[k] = gone[k] && passes(votes ? &votes->gone : nullptr,
                                    ndt::base_key(model, model.cells.keys()[k]), c.vote_threshold);
    for (std::size_t i = 0; i < m; ++i) {
        const std::int32_t v = model.point_voxel[i];
        if (v < 0) {
            r.reference_score[i] = std::numeric_limits<float>::quiet_NaN();
            continue;
        }
        r.reference_observed[i] = ch.map_observed[v];
        r.reference_score[i] = ch.map_gone[v];
        r.reference_change[i] = gone[v];
    }
    return r;
}

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext&) {
    Stopwatch clock;
    auto changes = compare(model, scan, config);
    if (!changes) return changes.error();
    const double compare_ms = clock.ms();
    ChangeResult r = to_result(model, *changes, config, nullptr);
    r.timings.push_back({"compare", compare_ms});
    return r;
}

}  // namespace mapdiff::ndt_class
