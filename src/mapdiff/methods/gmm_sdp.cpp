#include "mapdiff/methods/gmm_sdp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <span>

#include "mapdiff/core/downsample.hpp"
#include "mapdiff/core/veil.hpp"
#include "mapdiff/core/voxel_counts.hpp"
#include "mapdiff/methods/gmm_detect.hpp"
#include "mapdiff/methods/gmm_model_file.hpp"
#include "mapdiff/methods/gmm_split_em.hpp"
#include "mapdiff/methods/gmm_tiles.hpp"
#include "mapdiff/methods/platform.hpp"

namespace mapdiff::gmm_sdp {

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"voxel_size_m", &Config::voxel_size_m, "m",
         "voxel grid the reference (and, for the reference side, the scan) is simplified to"},
        {"tile_size_m", &Config::tile_size_m, "m",
         "split-EM (and its MDL choice of components) runs per square column of this side; 0: "
         "one mixture for everything, as in the paper"},
        {"max_points", &Config::max_points, "points",
         "split-EM uses at most this many of the voxel centroids (an even stride)"},
        {"min_sigma_m", &Config::min_sigma_m, "m",
         "its square is added to every covariance's diagonal (keeps flat components invertible)"},
        {"max_components", &Config::max_components, "",
         "split-EM stops at this many Gaussians (per tile)"},
        {"split_attempts", &Config::split_attempts, "",
         "components (worst entropy gap first) tried before split-EM stops; 1 as in the paper"},
        {"split_by_mass", &Config::split_by_mass, "",
         "split the component of largest points x entropy gap, not the largest gap (the paper)"},
        {"max_em_iterations", &Config::max_em_iterations, "", "EM iterations per split at most"},
        {"em_tolerance", &Config::em_tolerance, "nats/point",
         "EM stops when the log-likelihood gains less than this per point"},
        {"explain_probability", &Config::explain_probability, "",
         "a component explains a point alone when its posterior exceeds this (0.9 in the paper)"},
        {"probability", &Config::probability, "",
         "chi2 (F of chi-square, 3 dof, of d2) or paper (1 - exp(-d2/2))"},
        {"threshold", &Config::threshold, "",
         "a point is changed when its spatial difference probability exceeds this"},
        {"removed", &Config::removed, "",
         "also report reference points that disappeared (models the scan too)"},
        {"observed_radius_m", &Config::observed_radius_m, "m",
         "reference points within about this distance of scan points count as observed"},
        {"veil_filter", &Config::veil_filter, "",
         "mixed pixels: fit a one-scan reference without its own, report neither side's"},
        {"veil_angle_deg", &Config::veil_angle_deg, "deg",
         "veil filter: a neighbour within this angle of the nearer point's ray veils"},
        {"veil_surface", &Config::veil_surface, "",
         "veil filter: a mixed pixel is a change when the surface it lies nearer to is"},
        {"veil_grow", &Config::veil_grow, "",
         "veil filter: points most of whose 8 nearest are mixed pixels are left out of the fits"},
        {"field_of_view", &Config::field_of_view, "",
         "points in directions the other cloud's known sensor has no return in are not judged"},
        {"min_range_m", &Config::min_range_m, "m",
         "returns closer to their known sensor are the robot itself: left out (0: those at it)"},
        {"reference_origin", &Config::reference_origin, "m",
         "'x y z': where a one-scan reference without a sensor pose was taken (world)"},
    };
    return table;
}

std::string validate(const Config& c) {
    if (!(c.voxel_size_m >= 0)) return "voxel_size_m must be >= 0 (0: no voxel grid)";
    if (!(c.tile_size_m >= 0)) return "tile_size_m must be >= 0 (0: one mixture)";
    if (c.tile_size_m > 0 && c.tile_size_m < c.voxel_size_m)
        return "tile_size_m must be at least voxel_size_m";
    if (c.max_points < 100) return "max_points must be >= 100";
    if (!(c.min_sigma_m > 0)) return "min_sigma_m must be > 0";
    if (c.max_components < 1 || c.max_components > 4096)
        return "max_components must be in [1, 4096]";
    if (c.split_attempts < 1) return "split_attempts must be >= 1";
    if (c.max_em_iterations < 1) return "max_em_iterations must be >= 1";
    if (!(c.em_tolerance > 0)) return "em_tolerance must be > 0";
    if (!(c.explain_probability > 0 && c.explain_probability < 1))
        return "explain_probability must be in (0, 1)";
    if (!(c.threshold > 0 && c.threshold < 1)) return "threshold must be in (0, 1)";
    if (c.probability != "chi2" && c.probability != "paper")
        return "probability must be chi2 or paper";
    if (!(c.observed_radius_m > 0)) return "observed_radius_m must be > 0";
    if (!(c.veil_angle_deg > 0 && c.veil_angle_deg < 90))
        return "veil_angle_deg must be in (0, 90)";
    if (!(c.min_range_m >= 0)) return "min_range_m must be >= 0";
    if (!c.reference_origin.empty() && !parse_position(c.reference_origin))
        return "reference_origin must be three numbers 'x y z'";
    return {};
}

std::string build_settings_differ(const Model& model, const Config& b) {
    const Config& a = model.built_with;
    std::string d;
    const auto differs = [&](const char* key, double x, double y) {
        if (x == y) return;
        d.append(d.empty() ? "" : ", ").append(key).append("=").append(detail::format_double(x));
        d.append(" (now ").append(detail::format_double(y)).append(")");
    };
    const auto flag_differs = [&](const char* key, bool x, bool y) {
        if (x == y) return;
        d.append(d.empty() ? "" : ", ")
            .append(key)
            .append(x ? "=true (now false)" : "=false (now true)");
    };
    differs("voxel_size_m", a.voxel_size_m, b.voxel_size_m);
    differs("tile_size_m", a.tile_size_m, b.tile_size_m);
    differs("max_points", a.max_points, b.max_points);
    differs("min_sigma_m", a.min_sigma_m, b.min_sigma_m);
    differs("max_components", a.max_components, b.max_components);
    differs("split_attempts", a.split_attempts, b.split_attempts);
    flag_differs("split_by_mass", a.split_by_mass, b.split_by_mass);
    differs("max_em_iterations", a.max_em_iterations, b.max_em_iterations);
    differs("em_tolerance", a.em_tolerance, b.em_tolerance);
    if (model.reference_sensor) {
        flag_differs("veil_filter", a.veil_filter, b.veil_filter);
        if (a.veil_filter && b.veil_filter) {
            differs("veil_angle_deg", a.veil_angle_deg, b.veil_angle_deg);
            flag_differs("veil_grow", a.veil_grow, b.veil_grow);
        }
        differs("min_range_m", a.min_range_m, b.min_range_m);
    }
    return d;
}

std::vector<Eigen::Vector3f> preprocess(const PointCloud& cloud, const Config& c) {
    std::vector<Eigen::Vector3f> points;
    if (c.voxel_size_m > 0) {
        points = voxel_downsample(cloud, c.voxel_size_m).points;
    } else {
        for (const auto& p : cloud.points)
            if (p.allFinite()) points.push_back(p);
    }
    const auto cap = static_cast<std::size_t>(c.max_points);
    if (points.size() <= cap) return points;
    std::vector<Eigen::Vector3f> kept(cap);
    for (std::size_t j = 0; j < cap; ++j) kept[j] = points[j * points.size() / cap];
    return kept;
}

namespace {

gmm::SplitEmSettings split_settings(const Config& c) {
    gmm::SplitEmSettings s;
    s.em.max_iterations = c.max_em_iterations;
    s.em.tolerance = c.em_tolerance;
    s.em.min_variance_m2 = c.min_sigma_m * c.min_sigma_m;
    s.max_components = c.max_components;
    s.split_attempts = c.split_attempts;
    s.split_by_mass = c.split_by_mass;
    return s;
}

// Coarse cells of side r that hold scan points, dilated by one cell: one lookup tells whether a
// scan point lies within about r of a reference point.
VoxelMap<std::uint8_t> observed_cells(std::span<const Eigen::Vector3f> points,
                                      double r,
                                      int threads) {
    const VoxelCounts cells = VoxelCounts::of(points, r, threads);
    VoxelMap<std::uint8_t> dilated(r);
    for (const VoxelKey& key : cells.keys())
        for (const VoxelKey& d : neighbourhood27()) dilated[key + d] = 1;
    return dilated;
}

double reach_d2(const Config& c) {
    return gmm::reach_for(gmm::threshold_d2(c.threshold, c.probability == "chi2"));
}

// The model's own index when it was made for this config's reach, else a new one.
std::shared_ptr<const gmm::ScoreIndex> index_for(const Model& m, const Config& c) {
    if (m.index && gmm::reach_of(*m.index) == reach_d2(c)) return m.index;
    return gmm::make_score_index(m.mixture, reach_d2(c));
}

VeilConfig veil_config(const Config& c) {
    VeilConfig v;
    v.min_angle_deg = c.veil_angle_deg;
    return v;
}

// preprocess() of the cloud without its flagged points (none flagged: an empty list), which
// become NaN, and the voxel grid skips those.
std::vector<Eigen::Vector3f> preprocess_without(const PointCloud& cloud,
                                                std::span<const std::uint8_t> flagged,
                                                const Config& c) {
    if (flagged.empty()) return preprocess(cloud, c);
    PointCloud kept;
    kept.origin = cloud.origin;
    kept.points = without_flagged(cloud.points, flagged);
    kept.width = static_cast<std::uint32_t>(kept.points.size());
    return preprocess(kept, c);
}

// Flags of either list (empty lists flag nothing; both empty: empty).
std::vector<std::uint8_t> either(std::span<const std::uint8_t> a, std::span<const std::uint8_t> b) {
    if (a.empty()) return {b.begin(), b.end()};
    if (b.empty()) return {a.begin(), a.end()};
    std::vector<std::uint8_t> out(a.size());
    for (std::size_t i = 0; i < a.size(); ++i) out[i] = a[i] || b[i];
    return out;
}

// Whether point i, a mixed pixel, belongs to a changed surface (veil_surfaces; none given: no).
bool on_changed_surface(std::span<const std::int64_t> surface,
                        std::span<const std::uint8_t> changed,
                        std::size_t i) {
    if (surface.empty() || surface[i] < 0) return false;
    return changed[static_cast<std::size_t>(surface[i])] != 0;
}

// The mixed pixels a fit leaves out: the filter's, grown by their neighbours with veil_grow.
std::vector<std::uint8_t> fitted_without(std::span<const Eigen::Vector3f> points,
                                         std::span<const std::uint8_t> veiled,
                                         const Config& c,
                                         const RunContext& ctx) {
    if (!c.veil_grow || veiled.empty()) return {veiled.begin(), veiled.end()};
    return grown_veil(points, veiled, VeilConfig{}.neighbours, ctx.threads);
}

// The points without those at the sensor (NaN), where it is known.
std::vector<Eigen::Vector3f> with_returns(std::span<const Eigen::Vector3f> points,
                                          const std::optional<Eigen::Vector3f>& sensor) {
    if (!sensor) return {points.begin(), points.end()};
    return without_flagged(points, near_sensor(points, *sensor, kAtSensor_m));
}

gmm::ScoreSettings score_settings(const Config& c, int threads) {
    gmm::ScoreSettings s;
    s.explain_probability = c.explain_probability;
    s.chi_square = c.probability == "chi2";
    s.threads = threads;
    return s;
}

}  // namespace

Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx) {
    std::vector<std::uint8_t> veiled, near;
    std::vector<std::int64_t> surface;
    const auto sensor = mapdiff::reference_sensor(reference, config.reference_origin);
    if (sensor) near = near_sensor(reference.points, *sensor, config.min_range_m);
    // A no-return point is nobody's neighbour in the veil tests (its ray has no direction).
    const std::vector<Eigen::Vector3f> scene = with_returns(reference.points, sensor);
    if (config.veil_filter && sensor) {
        veiled = veiled_points(scene, *sensor, veil_config(config), ctx.threads);
        surface = config.veil_surface
                      ? veil_surfaces(scene, veiled, *sensor, veil_config(config), ctx.threads)
                      : std::vector<std::int64_t>(veiled.size(), -1);
    }
    const std::vector<Eigen::Vector3f> points = preprocess_without(
        reference, either(fitted_without(scene, veiled, config, ctx), near), config);
    auto tiled = gmm::split_em_tiled(points, split_settings(config), config.tile_size_m, ctx);
    if (!tiled) return tiled.error();
    gmm::SplitEmResult& fit = tiled->fit;
    Model m;
    m.mixture = std::move(fit.mixture);
    m.tiles = tiled->tiles;
    m.origin = reference.origin;
    m.built_with = config;
    m.reference_size = reference.size();
    m.em_points = points.size();
    m.cost = fit.cost;
    m.log_likelihood = fit.log_likelihood;
    m.em_iterations = fit.em_iterations;
    m.reference_sensor = sensor.has_value();
    m.reference_points = reference.points;
    m.reference_veiled = std::move(veiled);
    m.reference_surface = std::move(surface);
    m.reference_near = std::move(near);
    if (sensor)
        m.reference_view =
            std::make_shared<SampledDirections>(without_flagged(reference.points, m.reference_near),
                                                *sensor, VeilConfig{}.neighbour_deg);
    m.index = gmm::make_score_index(m.mixture, reach_d2(config));
    return m;
}

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx) {
    ChangeResult result;
    const auto threshold = static_cast<float>(config.threshold);
    Stopwatch appear_clock;
    result.scan_score = gmm::difference_probability(*index_for(model, config), scan.points,
                                                    score_settings(config, ctx.threads));
    result.scan_change.resize(scan.size());
    for (std::size_t i = 0; i < scan.size(); ++i)
        result.scan_change[i] = result.scan_score[i] > threshold;  // false for NaN
    result.timings.push_back({"appeared", appear_clock.ms()});
    // A scan with its sensor pose (`detect --scan-pose` sets it) is one sensor's: its mixed
    // pixels among the changes are not new; the score stays p_diff. Without one, its rays are
    // not known (a merged cloud, or one given in the reference frame) and it is left alone.
    // A model from a file has no reference points to score.
    const bool removed_side = config.removed && !model.reference_points.empty();
    const Eigen::Vector3f sensor = sensor_position(scan);
    const std::vector<std::uint8_t> scan_near =
        scan.sensor_pose ? near_sensor(scan.points, sensor, config.min_range_m)
                         : std::vector<std::uint8_t>{};
    for (std::size_t i = 0; i < scan_near.size(); ++i)
        if (scan_near[i]) result.scan_change[i] = 0;
    // Outside the reference's view (its sensor known): not judged, so not new.
    if (config.field_of_view && model.reference_view) {
        Field f("unseen", ScalarType::UInt8, scan.size());
        auto flags = f.as<std::uint8_t>();
        const std::vector<std::uint8_t> unseen =
            unsampled(*model.reference_view, scan.points, result.scan_change);
        for (std::size_t i = 0; i < scan.size(); ++i)
            if ((flags[i] = unseen[i])) result.scan_change[i] = 0;
        result.scan_fields.push_back(std::move(f));
    }
    const bool veil = config.veil_filter && scan.sensor_pose.has_value();
    // The removed side leaves every mixed pixel out of the scan's mixture, so then all points
    // are tested at once; a point's flag does not depend on which others are tested.
    std::vector<std::uint8_t> scan_veiled;
    std::vector<Eigen::Vector3f> scan_scene;  // as in build
    if (veil) {
        Stopwatch veil_clock;
        const VeilConfig v = veil_config(config);
        scan_scene = with_returns(scan.points, sensor);
        scan_veiled = removed_side
                          ? veiled_points(scan_scene, sensor, v, ctx.threads)
                          : veiled_points(scan_scene, result.scan_change, sensor, v, ctx.threads);
        std::vector<std::uint8_t> candidates(scan.size());
        for (std::size_t i = 0; i < scan.size(); ++i)
            candidates[i] = scan_veiled[i] && result.scan_change[i];
        const std::vector<std::int64_t> surface =
            config.veil_surface ? veil_surfaces(scan_scene, candidates, sensor, v, ctx.threads)
                                : std::vector<std::int64_t>{};
        const std::vector<std::uint8_t> changed = result.scan_change;
        Field f("veiled", ScalarType::UInt8, scan.size());
        auto flags = f.as<std::uint8_t>();
        for (std::size_t i = 0; i < scan.size(); ++i) {
            flags[i] = candidates[i] && !on_changed_surface(surface, changed, i);
            if (flags[i]) result.scan_change[i] = 0;
        }
        result.scan_fields.push_back(std::move(f));
        result.timings.push_back({"veil", veil_clock.ms()});
    }
    if (!removed_side) return result;

    // Roles swapped: the scan's mixture explains the reference points.
    Stopwatch scan_model_clock;
    Config scan_config = model.built_with;
    const std::vector<Eigen::Vector3f> scan_points = preprocess_without(
        scan, either(fitted_without(scan_scene, scan_veiled, config, ctx), scan_near), scan_config);
    auto scan_fit =
        gmm::split_em_tiled(scan_points, split_settings(scan_config), scan_config.tile_size_m, ctx);
    if (!scan_fit) return scan_fit.error();
    result.timings.push_back({"scan_model", scan_model_clock.ms()});
    Stopwatch removed_clock;
    const std::vector<float> p =
        gmm::difference_probability(*gmm::make_score_index(scan_fit->fit.mixture, reach_d2(config)),
                                    model.reference_points, score_settings(config, ctx.threads));
    // The robot's own returns saw nothing of the scene.
    const VoxelMap<std::uint8_t> seen =
        scan_near.empty() ? observed_cells(scan.points, config.observed_radius_m, ctx.threads)
                          : observed_cells(without_flagged(scan.points, scan_near),
                                           config.observed_radius_m, ctx.threads);
    // A reference point in a direction the scan's sensor has no return in was not observed.
    std::optional<SampledDirections> scan_view;
    if (config.field_of_view && scan.sensor_pose)
        scan_view.emplace(without_flagged(scan.points, scan_near), sensor,
                          VeilConfig{}.neighbour_deg);
    const std::size_t n = model.reference_points.size();
    result.reference_change.assign(n, 0);
    result.reference_observed.assign(n, 0);
    result.reference_score.assign(n, 0.0f);
    for (std::size_t i = 0; i < n; ++i) {
        const Eigen::Vector3f& x = model.reference_points[i];
        if (!x.allFinite()) {
            result.reference_score[i] = std::numeric_limits<float>::quiet_NaN();
            continue;
        }
        const bool near = !model.reference_near.empty() && model.reference_near[i];
        const bool observed =
            !near && seen.contains(seen.key_of(x)) && (!scan_view || scan_view->sampled(x));
        result.reference_observed[i] = observed;
        result.reference_score[i] = observed ? p[i] : 0.0f;
        result.reference_change[i] = observed && p[i] > threshold;
    }
    // Mixed pixels last: one is gone only with the surface it belongs to.
    if (!model.reference_veiled.empty()) {
        const std::vector<std::uint8_t> changed = result.reference_change;
        for (std::size_t i = 0; i < n; ++i)
            if (model.reference_veiled[i])
                result.reference_change[i] =
                    changed[i] && config.veil_surface &&
                    on_changed_surface(model.reference_surface, changed, i);
    }
    result.timings.push_back({"removed", removed_clock.ms()});
    return result;
}

Expected<void> Method::save_model(const std::filesystem::path& path, const Model& m) {
    return gmm::save_model(path, m);
}

Expected<Model> Method::load_model(const std::filesystem::path& path, const Config& c) {
    auto m = gmm::load_model(path);
    if (!m) return m;
    m->index = gmm::make_score_index(m->mixture, reach_d2(c));
    if (std::string d = build_settings_differ(*m, c); !d.empty()) {
        std::string message = path.string();
        message.append(": model built with ")
            .append(d)
            .append(", which the method's parameters do not match (set them the same)");
        return make_error(std::move(message));
    }
    return m;
}

}  // namespace mapdiff::gmm_sdp
