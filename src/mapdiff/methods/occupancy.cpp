#include "mapdiff/methods/occupancy.hpp"

#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <sstream>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/veil.hpp"
#include "mapdiff/methods/ground.hpp"
#include "mapdiff/methods/occupancy_beams.hpp"
#include "mapdiff/methods/occupancy_clusters.hpp"
#include "mapdiff/methods/occupancy_cull.hpp"
#include "mapdiff/methods/occupancy_distance.hpp"
#include "mapdiff/methods/occupancy_features.hpp"
#include "mapdiff/methods/occupancy_visibility.hpp"

namespace mapdiff::occupancy {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

SphericalNoise noise_of(const Config& c) {
    return {c.sigma_range_m, c.sigma_azimuth_deg * kDeg, c.sigma_elevation_deg * kDeg};
}

void index_occupied(Model& m) {
    const std::vector<VoxelKey> keys = m.map.occupied_keys();
    m.occupied = VoxelMap<std::uint8_t>(m.map.resolution_m());
    m.occupied.reserve(keys.size());
    std::vector<Eigen::Vector3f> centres;
    centres.reserve(keys.size());
    for (const VoxelKey& k : keys) {
        m.occupied.insert(k);
        centres.push_back(m.map.centre(k));
    }
    m.centre_groups = runs_by_block(keys, centres);
    m.centres = std::make_shared<const std::vector<Eigen::Vector3f>>(std::move(centres));
    m.beams = std::make_shared<const BeamIndex>(m.map);
}

Field byte_field(const std::string& name, const std::vector<std::uint8_t>& v) {
    Field f(name, ScalarType::UInt8, v.size());
    std::copy(v.begin(), v.end(), f.as<std::uint8_t>().begin());
    return f;
}

}  // namespace

const std::vector<Param<Config>>& params() {
    static const std::vector<Param<Config>> table{
        {"resolution_m", &Config::resolution_m, "m",
         "map voxel edge when the map is built from a reference cloud (an OctoMap keeps its own)"},
        {"reference_origin", &Config::reference_origin, "m",
         "'x y z': where a reference cloud without a sensor pose was scanned from (world)"},
        {"sigma_range_m", &Config::sigma_range_m, "m", "range noise (standard deviation)"},
        {"sigma_azimuth_deg", &Config::sigma_azimuth_deg, "deg", "azimuth noise"},
        {"sigma_elevation_deg", &Config::sigma_elevation_deg, "deg", "elevation noise"},
        {"threshold", &Config::threshold, "",
         "a point or voxel is changed when its squared Mahalanobis distance D^2 exceeds this"},
        {"k", &Config::k, "points", "nearest neighbours tried for the voxel correction"},
        {"voxel_correction", &Config::voxel_correction, "",
         "subtract the voxel centre-to-boundary distance (Algorithm 2)"},
        {"zero_inside_voxels", &Config::zero_inside_voxels, "",
         "observed scan points inside occupied map voxels, and crossed voxels holding one, "
         "score 0 without a search (the distance Algorithm 2 approximates)"},
        {"max_range_m", &Config::max_range_m, "m", "beams are followed this far (0: no limit)"},
        {"min_range_m", &Config::min_range_m, "m",
         "returns closer to their sensor are the robot itself: left out (0: only those at it)"},
        {"ground", &Config::ground, "", "remove ground points before comparison (Himmelsbach)"},
        {"ground_max_slope", &Config::ground_max_slope, "", "steepest ground line (dz/dr)"},
        {"ground_max_distance_m", &Config::ground_max_distance_m, "m",
         "a point this close (vertically) to a ground line is ground"},
        {"ground_sensor_height_m", &Config::ground_sensor_height_m, "m",
         "sensor height above the ground (0: estimated from the scan)"},
        {"removed", &Config::removed, "", "also report occupied map voxels that disappeared"},
        {"min_hit_fraction", &Config::min_hit_fraction, "",
         "disappearing: a map voxel is never gone when fewer than this fraction of the reference "
         "beams that reached it ended in it (0: off, the paper)"},
        {"veil_filter", &Config::veil_filter, "",
         "mixed pixels: leave reference scans' out of the map, do not report scan ones as new"},
        {"veil_neighbour_deg", &Config::veil_neighbour_deg, "deg",
         "veil filter: rays this close are neighbours"},
        {"veil_angle_deg", &Config::veil_angle_deg, "deg",
         "veil filter: a neighbour within this angle of the nearer point's ray veils"},
        {"veil_neighbours", &Config::veil_neighbours, "rays",
         "veil filter: the nearest rays (by angle) that judge a point"},
        {"clusters", &Config::clusters, "",
         "cluster the candidates (HDBSCAN) and keep only those of dynamic clusters"},
        {"min_cluster_size", &Config::min_cluster_size, "points",
         "HDBSCAN minimum cluster size; smaller groups of candidates are noise"},
        {"min_samples", &Config::min_samples, "points",
         "HDBSCAN density neighbourhood, counting the point (0: min_cluster_size)"},
        {"classifier", &Config::classifier, "",
         "cluster classifier: median, min, max (threshold rules T_med, T_min, T_max), forest "
         "(random forest) or none (every cluster dynamic)"},
        {"classify_threshold", &Config::classify_threshold, "",
         "threshold rules: a cluster is dynamic when its statistic of D^2 exceeds this"},
        {"forest_model", &Config::forest_model, "",
         "classifier=forest: XGBoost model file from `mapdiff train` (empty: the shipped one)"},
    };
    return table;
}

std::string validate(const Config& c) {
    if (!(c.resolution_m >= 0.005 && c.resolution_m <= 10))
        return "resolution_m must be in [0.005, 10]";
    if (!(c.sigma_range_m > 0) || !(c.sigma_azimuth_deg > 0) || !(c.sigma_elevation_deg > 0))
        return "sigma_range_m, sigma_azimuth_deg and sigma_elevation_deg must be > 0";
    if (!(c.threshold >= 0)) return "threshold must be >= 0";
    if (c.k < 1 || c.k > 64) return "k must be in [1, 64]";
    if (!(c.max_range_m >= 0)) return "max_range_m must be >= 0";
    if (!(c.min_range_m >= 0)) return "min_range_m must be >= 0";
    if (!(c.ground_max_slope >= 0) || !(c.ground_max_distance_m >= 0) ||
        !(c.ground_sensor_height_m >= 0))
        return "ground_max_slope, ground_max_distance_m and ground_sensor_height_m must be >= 0";
    if (!c.reference_origin.empty() && !parse_position(c.reference_origin))
        return "reference_origin must be three numbers 'x y z'";
    if (!(c.min_hit_fraction >= 0 && c.min_hit_fraction <= 1))
        return "min_hit_fraction must be in [0, 1]";
    if (c.min_cluster_size < 2) return "min_cluster_size must be >= 2";
    if (c.min_samples < 0) return "min_samples must be >= 0";
    if (auto rule = parse_rule(c.classifier); !rule) return rule.error().message;
    if (!(c.classify_threshold >= 0)) return "classify_threshold must be >= 0";
    if (!(c.veil_neighbour_deg > 0 && c.veil_neighbour_deg <= 10))
        return "veil_neighbour_deg must be in (0, 10]";
    if (!(c.veil_angle_deg > 0 && c.veil_angle_deg < 90))
        return "veil_angle_deg must be in (0, 90)";
    if (c.veil_neighbours < 2 || c.veil_neighbours > 64)
        return "veil_neighbours must be in [2, 64]";
    return {};
}

std::filesystem::path forest_model_path(const Config& c) {
    if (!c.forest_model.empty()) return c.forest_model;
    return MAPDIFF_DEFAULT_FOREST_MODEL;
}

namespace {
VeilConfig veil_config(const Config& c) {
    VeilConfig v;
    v.neighbour_deg = c.veil_neighbour_deg;
    v.min_angle_deg = c.veil_angle_deg;
    v.neighbours = c.veil_neighbours;
    return v;
}

// A reference scan's points that go into the map: those beyond min_range_m and not at the sensor
// (no-returns), less their mixed pixels (core/veil.hpp) when `veil` (their rays are the
// sensor's). Mixed pixels would mark voxels in free space occupied, which the scans' beams then
// cross (false disappearing voxels) and new objects' points then lie near (missed appearing ones).
std::vector<Eigen::Vector3f> map_points(std::span<const Eigen::Vector3f> points,
                                        const Eigen::Vector3f& sensor,
                                        const Config& c,
                                        bool veil,
                                        int threads) {
    auto kept = without_flagged(points, near_sensor(points, sensor, c.min_range_m));
    if (!veil || !c.veil_filter) return kept;
    return without_flagged(kept, veiled_points(kept, sensor, veil_config(c), threads));
}

// What a cluster's features depend on: the noise of its D^2 (eq. 1), the candidates' test, the
// voxels and Algorithm 2's neighbours, the clusters, and the points set aside before.
constexpr std::array kFeatureSettings{
    "resolution_m",        "sigma_range_m",    "sigma_azimuth_deg",
    "sigma_elevation_deg", "threshold",        "k",
    "voxel_correction",    "ground",           "veil_filter",
    "veil_angle_deg",      "min_cluster_size", "min_samples",
    "min_hit_fraction"};

// The last step of every build: number the occupied voxels (a map with none is an error) and
// load the forest the classifier needs.
Expected<Model> indexed(Model m, const Config& c) {
    index_occupied(m);
    if (m.centres->empty()) return make_error("the reference map has no occupied voxels");
    if (c.clusters && c.classifier == "forest") {
        const std::filesystem::path path = forest_model_path(c);
        auto forest = Forest::load(path);
        if (!forest) return forest.error();
        if (forest->columns() != kFeatureCount)
            return make_error("forest model " + path.string() + ": it takes " +
                              std::to_string(forest->columns()) + " features, this build " +
                              std::to_string(kFeatureCount));
        const std::string differ =
            forest_settings_differ(*forest, path.string(), feature_settings(describe(params(), c)));
        if (!differ.empty()) return make_error(differ);
        m.forest = std::make_shared<const Forest>(std::move(forest).value());
    }
    return m;
}

// The see-through marks (occupancy_beams.hpp) from the beams that built the map: each scan's
// kept points with its sensor, counted over the finished, indexed map.
void mark_see_through(Model& m,
                      std::span<const std::vector<Eigen::Vector3f>> points,
                      std::span<const Eigen::Vector3f> sensors,
                      const Config& c,
                      int threads) {
    if (!(c.min_hit_fraction > 0)) return;
    BeamCounts counts = zero_counts(m.centres->size());
    for (std::size_t k = 0; k < points.size(); ++k)
        count_beams(m.map, m.occupied, points[k], sensors[k], c.max_range_m, threads, counts);
    m.see_through = see_through(counts, c.min_hit_fraction);
}
}  // namespace

std::string feature_settings(std::span<const ParamInfo> parameters) {
    std::string out;
    for (const char* key : kFeatureSettings)
        for (const ParamInfo& p : parameters)
            // Off (the paper's rule) it is left out, so forests trained before it existed match.
            if (p.key == key && !(p.key == "min_hit_fraction" && p.value == "0"))
                out.append(out.empty() ? "" : " ").append(key).append("=").append(p.value);
    return out;
}

std::string forest_settings_differ(const Forest& forest,
                                   const std::string& name,
                                   const std::string& settings) {
    if (forest.trained_with.empty() || forest.trained_with == settings) return "";
    std::istringstream was(forest.trained_with), now(settings);
    std::string a, b, trained, current;
    while (was >> a && now >> b)
        if (a != b) {
            trained.append(trained.empty() ? "" : " ").append(a);
            current.append(current.empty() ? "" : " ").append(b);
        }
    return "forest model " + name + ": trained with " + trained + " (now " + current +
           "); set them the same, or train a forest for these settings (mapdiff train)";
}

Expected<Model> build(const PointCloud& reference, const Config& c, const RunContext& ctx) {
    Model m;
    if (is_octomap_cloud(reference)) {
        auto map = map_from_octomap_cloud(reference);
        if (!map) return map.error();
        m.map = std::move(map).value();
        m.from_octomap = true;
    } else {
        const auto given = parse_position(c.reference_origin);
        if (!reference.sensor_pose && !given)
            return make_error(
                "the occupancy method needs where the reference was scanned from: give an "
                "OctoMap (.bt, .ot), a cloud with its sensor pose (PCD VIEWPOINT, PLY "
                "viewpoint) or --set reference_origin='x y z'");
        const Eigen::Vector3f sensor =
            given ? Eigen::Vector3f((*given - reference.origin).cast<float>())
                  : sensor_position(reference);
        m.map = OccupancyMap(c.resolution_m);
        // A cloud with its own sensor pose is one scan, whose mixed pixels can be told from
        // its rays; a cloud placed at a given origin may be a merged map, whose rays are not
        // the sensor's.
        std::vector<Eigen::Vector3f> kept =
            map_points(reference.points, sensor, c, !given, ctx.threads);
        m.map.insert_scan(kept, sensor, c.max_range_m, ctx.threads);
        auto done = indexed(std::move(m), c);
        if (done)
            mark_see_through(*done, std::span(&kept, 1), std::span(&sensor, 1), c, ctx.threads);
        return done;
    }
    return indexed(std::move(m), c);
}

Expected<Model> build_scans(std::span<const PointCloud> scans,
                            const Config& c,
                            const RunContext& ctx) {
    if (scans.empty()) return make_error("no reference scans");
    Model m;
    m.map = OccupancyMap(c.resolution_m);
    std::vector<std::vector<Eigen::Vector3f>> kept;  // for the see-through counts
    std::vector<Eigen::Vector3f> sensors;
    for (std::size_t k = 0; k < scans.size(); ++k) {
        if (!scans[k].sensor_pose)
            return make_error("reference scan " + std::to_string(k) + " has no sensor pose");
        if (scans[k].origin != scans.front().origin)
            return make_error("reference scan " + std::to_string(k) +
                              " has another origin than scan 0");
        const Eigen::Vector3f sensor = sensor_position(scans[k]);
        std::vector<Eigen::Vector3f> points =
            map_points(scans[k].points, sensor, c, true, ctx.threads);
        m.map.insert_scan(points, sensor, c.max_range_m, ctx.threads);
        if (c.min_hit_fraction > 0) {
            kept.push_back(std::move(points));
            sensors.push_back(sensor);
        }
        ctx.report("occupancy: reference scans", double(k + 1) / double(scans.size()));
    }
    auto done = indexed(std::move(m), c);
    if (done) mark_see_through(*done, kept, sensors, c, ctx.threads);
    return done;
}

namespace {

// zero_inside_voxels: the observed scan points that lie inside an occupied map voxel, and the
// occupied voxels (centres order) that hold one. Such a point's beam ended in the voxel, so the
// voxel is crossed too. Ground points count: they hold the floor's voxels.
struct Hits {
    std::vector<std::uint8_t> point_inside;
    std::vector<std::uint8_t> voxel_held;
};

Hits hits_of(const Model& model,
             std::span<const Eigen::Vector3f> points,
             std::span<const std::uint8_t> observed,
             int threads) {
    const std::size_t n = points.size();
    std::vector<std::int64_t> voxel(n, -1);
    parallel_for_chunks(n, threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
            if (!observed[i]) continue;
            const VoxelKey k = model.map.key_of(points[i]);
            // The index numbers the voxels as `occupied` does (both in occupied_keys() order).
            voxel[i] = model.beams ? model.beams->occupied_number(model.map, k)
                                   : model.occupied.index_of(k);
        }
    });
    Hits h{std::vector<std::uint8_t>(n, 0), std::vector<std::uint8_t>(model.centres->size(), 0)};
    for (std::size_t i = 0; i < n; ++i) {
        if (voxel[i] < 0) continue;
        h.point_inside[i] = 1;
        h.voxel_held[static_cast<std::size_t>(voxel[i])] = 1;
    }
    return h;
}

// Sections III-D and III-E: candidates of each direction clustered and classified; only members
// of dynamic clusters stay changes. Scan-side clusters first, then the reference side; ids in
// that order.
Expected<ChangeResult> finish(const Model& model,
                              std::span<const Eigen::Vector3f> points,
                              const Eigen::Vector3f& sensor,
                              const Config& c,
                              const RunContext& ctx,
                              ChangeResult result) {
    if (!c.clusters) return result;
    Stopwatch cluster_clock;
    hdbscan::Config h;
    h.min_cluster_size = c.min_cluster_size;
    h.min_samples = c.min_samples;
    h.threads = ctx.threads;
    // A scan whose only candidates are one object must still give that object a cluster.
    h.allow_single_cluster = true;
    auto appeared =
        cluster_candidates(points, result.scan_score, result.scan_change, sensor, true, h);
    if (!appeared) return appeared.error();
    std::vector<Cluster> clusters = std::move(appeared).value();
    if (!result.reference_change.empty()) {
        auto gone = cluster_candidates(*model.centres, result.reference_score,
                                       result.reference_change, sensor, false, h);
        if (!gone) return gone.error();
        clusters.insert(clusters.end(), std::make_move_iterator(gone->begin()),
                        std::make_move_iterator(gone->end()));
    }
    result.timings.push_back({"clustering", cluster_clock.ms()});

    Stopwatch classify_clock;
    const Rule rule = parse_rule(c.classifier).value();
    if (auto ok = classify(clusters, rule, c.classify_threshold, model.forest.get()); !ok)
        return ok.error();
    std::fill(result.scan_change.begin(), result.scan_change.end(), 0);
    std::fill(result.reference_change.begin(), result.reference_change.end(), 0);
    Field label("cluster", ScalarType::Int32, points.size());
    auto labels = label.as<std::int32_t>();
    std::fill(labels.begin(), labels.end(), -1);
    for (std::size_t k = 0; k < clusters.size(); ++k) {
        Cluster& cl = clusters[k];
        cl.id = static_cast<std::uint32_t>(k);
        auto& change = cl.appeared ? result.scan_change : result.reference_change;
        for (std::uint32_t i : cl.members) {
            if (cl.dynamic) change[i] = 1;
            if (cl.appeared) labels[i] = static_cast<std::int32_t>(k);
        }
    }
    result.scan_fields.push_back(std::move(label));
    result.clusters = std::move(clusters);
    result.timings.push_back({"classification", classify_clock.ms()});
    return result;
}

}  // namespace

Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& c,
                              const RunContext& ctx) {
    ChangeResult result;
    const std::size_t n = scan.size();
    const Eigen::Vector3f sensor = sensor_position(scan);
    const SphericalNoise noise = noise_of(c);
    DistanceConfig dist;
    dist.noise = noise;
    dist.k = c.k;
    dist.half_voxel_m = c.voxel_correction ? static_cast<float>(model.map.resolution_m() / 2) : 0;
    const auto threshold = static_cast<float>(c.threshold);
    const double seam = std::min(std::numbers::pi, 40 * noise.sigma_azimuth_rad);

    Stopwatch ground_clock;
    std::vector<std::uint8_t> ground(n, 0);
    if (c.ground) {
        GroundConfig g;
        g.max_slope = c.ground_max_slope;
        g.max_distance_m = c.ground_max_distance_m;
        if (c.ground_sensor_height_m > 0) g.sensor_height_m = c.ground_sensor_height_m;
        ground = segment_ground(scan.points, sensor, g, ctx.threads);
    }
    result.timings.push_back({"ground", ground_clock.ms()});

    Stopwatch ray_clock;
    // Returns within min_range_m, and no-returns at the sensor, cast no beam.
    std::vector<std::uint8_t> use = near_sensor(scan.points, sensor, c.min_range_m);
    for (auto& u : use) u = !u;
    Visibility vis = cast_visibility(model.map, model.occupied, scan.points, use, sensor,
                                     c.max_range_m, ctx.threads, model.beams.get());
    const Hits hits = c.zero_inside_voxels
                          ? hits_of(model, scan.points, vis.point_observed, ctx.threads)
                          : Hits{std::vector<std::uint8_t>(n, 0), {}};
    result.timings.push_back({"raycast", ray_clock.ms()});

    // Appearing: observed, non-ground scan points against the occupied voxels within reach.
    Stopwatch appear_clock;
    float reach = 0;
    for (const Eigen::Vector3f& p : scan.points)
        if (is_finite(p)) reach = std::max(reach, (p - sensor).norm());
    DistanceConfig appear = dist;
    appear.set_reach_m = reach + 1.0f;  // the voxels within reach, tested as they are indexed
    appear.set_groups = model.centre_groups;
    std::vector<std::uint8_t> candidate(n);
    for (std::size_t i = 0; i < n; ++i)
        candidate[i] = vis.point_observed[i] && !ground[i] && !hits.point_inside[i];
    // Only the voxels near the queries are indexed (their box in range and elevation, the map's
    // blocks near them); the scores are those of the index over all of the voxels within reach
    // (culled_distances).
    result.scan_score =
        culled_distances(*model.centres, scan.points, candidate, sensor, appear, seam, ctx.threads);
    result.scan_change.resize(n);
    for (std::size_t i = 0; i < n; ++i) result.scan_change[i] = result.scan_score[i] > threshold;
    result.timings.push_back({"appearing", appear_clock.ms()});

    // Mixed pixels: only the candidates are tested, the score stays their D^2.
    Stopwatch veil_clock;
    std::vector<std::uint8_t> veiled(n, 0);
    if (c.veil_filter) {
        veiled =
            veiled_points(scan.points, result.scan_change, sensor, veil_config(c), ctx.threads);
        for (std::size_t i = 0; i < n; ++i)
            if (veiled[i]) result.scan_change[i] = 0;
    }
    result.scan_fields.push_back(byte_field("veiled", veiled));
    result.timings.push_back({"veil", veil_clock.ms()});
    result.scan_fields.push_back(byte_field("observed", vis.point_observed));
    if (c.ground) result.scan_fields.push_back(byte_field("ground", ground));
    if (!c.removed) return finish(model, scan.points, sensor, c, ctx, std::move(result));

    // Disappearing: crossed occupied voxels against every scan point.
    Stopwatch gone_clock;
    const std::vector<Eigen::Vector3f>& centres = *model.centres;
    std::vector<Eigen::Vector3f> crossed;
    std::vector<std::uint32_t> crossed_index;
    // A see-through voxel (min_hit_fraction) stays observed, but a beam through it is no news.
    const std::vector<std::uint8_t>& see = model.see_through;
    const std::vector<std::uint8_t>& held = hits.voxel_held;
    for (std::size_t v = 0; v < centres.size(); ++v)
        if (vis.voxel_crossed[v] && (see.empty() || !see[v]) && (held.empty() || !held[v])) {
            crossed.push_back(centres[v]);
            crossed_index.push_back(static_cast<std::uint32_t>(v));
        }
    const SphericalIndex scan_index(scan.points, sensor, noise, seam, ctx.threads);
    const std::vector<float> gone = distances(scan_index, crossed, {}, sensor, dist, ctx.threads);
    const std::size_t m = centres.size();
    result.reference_points = SharedPoints(model.centres);     // shared, not copied
    result.reference_observed = std::move(vis.voxel_crossed);  // read above, not after
    result.reference_score.assign(m, 0.0f);
    result.reference_change.assign(m, 0);
    for (std::size_t j = 0; j < crossed.size(); ++j) {
        result.reference_score[crossed_index[j]] = gone[j];
        result.reference_change[crossed_index[j]] = gone[j] > threshold;
    }
    result.timings.push_back({"disappearing", gone_clock.ms()});
    return finish(model, scan.points, sensor, c, ctx, std::move(result));
}

}  // namespace mapdiff::occupancy
