// mapdiff sequence: one reference, many posed scans; per-scan results plus the accumulated
// change map (DESIGN.md "Contracts"). ndt-class votes over the sequence (its online mode); a
// method that reports clusters (occupancy) maps them over the sortie (change_tracker.hpp): its
// change map is the confirmed clusters, each printed as it is confirmed; other methods' change
// map is the union of each scan's changed points in the reference frame. The per-stage timing
// table (median and mean ms per scan) is printed at the end. With --align each scan is first
// aligned to the reference from its given pose (mapdiff/align/sequence_aligner.hpp); a scan
// whose alignment is not used is detected in that pose, with a warning line.

#include <algorithm>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>

#include "align_options.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/align/sequence_aligner.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/change_tracker.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/registry.hpp"
#include "report.hpp"
#include "scan_input.hpp"
#include "staging.hpp"

namespace mapdiff::cli {

namespace fs = std::filesystem;

namespace {

struct SequenceOptions {
    std::string method, reference, scans, poses, output, config;
    std::string reference_scans, reference_poses;  // optional: the scans the reference was made of
    BagInputOptions bag;
    std::vector<std::string> sets;
    std::string align = "none";  // icp, ndt, pf
    std::vector<std::string> align_sets;
    align::SequenceAlignConfig align_sequence;
    int threads = 0;
    int n_overlap = 2;
    double evidence = -1;       // change mapping's evidence minimum; < 0: the forest's, else 0
    double seen_in_place = -1;  // change mapping's presence limit; < 0: the forest's, else 1
    int retire_after = 0;       // change mapping's retiring window in scans; 0: never
};

// The confirmed clusters: id, scan, direction, status, supporting scans, score, points, box.
nlohmann::json confirmed_json(const ChangeTracker& tracker) {
    nlohmann::json out = nlohmann::json::array();
    const auto& clusters = tracker.map().clusters;
    for (std::size_t i = 0; i < clusters.size(); ++i) {
        const change_map::Cluster& c = clusters[i];
        if (!is_confirmed(c)) continue;
        const change_map::Box& b = c.observation.box;
        out.push_back(
            {{"id", i},
             {"scan", c.scan},
             {"direction",
              c.observation.kind == change_map::Kind::Appearing ? "appearing" : "disappearing"},
             {"status", status_name(c.status)},
             {"supporting_scans", c.supporting_scans},
             {"score", c.observation.score},
             {"points", c.observation.point_count},
             {"box_min", {b.min.x(), b.min.y(), b.min.z()}},
             {"box_max", {b.max.x(), b.max.y(), b.max.z()}}});
    }
    return out;
}

std::string scan_name(std::size_t i, const std::string& extension) {
    char digits[24];
    std::snprintf(digits, sizeof digits, "%06zu", i);
    return std::string(digits).append(extension);
}

// Reads every scan once so that a bad one fails before anything is written.
void validate_scans(const ScanInput& in, Progress& progress) {
    for (std::size_t i = 0; i < in.labels.size(); ++i) {
        progress.stage("checking " + in.labels[i]);
        const PointCloud scan = in.load(i);
        if (std::string p = check_input(scan); !p.empty()) throw Failure(in.labels[i] + ": " + p);
    }
}

nlohmann::json scan_json(const std::string& label,
                         const std::optional<double>& stamp,
                         const std::string& out,
                         const PointCloud& scan,
                         const ChangeResult& r) {
    nlohmann::json j{{"file", label},
                     {"output", out},
                     {"points", scan.size()},
                     {"nonfinite_points", count_nonfinite(scan)},
                     {"changed", r.scan_changed_count()}};
    if (stamp) j["stamp"] = *stamp;
    if (!r.reference_change.empty()) j["reference_changed"] = r.reference_changed_count();
    nlohmann::json timings = nlohmann::json::object();
    for (const StageTime& t : r.timings) timings[t.stage] = t.ms;
    j["timings_ms"] = timings;
    return j;
}

// The aligner of --align, its reference prepared once; empty for --align none.
std::optional<align::SequenceAligner> make_aligner(const SequenceOptions& o,
                                                   const PointCloud& reference,
                                                   const RunContext& ctx) {
    if (o.align == "none") return std::nullopt;
    const auto method = align::parse_method(o.align);
    if (!method) throw Failure("--align: " + method.error().message);
    auto prepared = align::prepare_reference(alignment_target(reference), *method,
                                             align_config(collect_settings(o.align_sets, "")), ctx);
    if (!prepared) throw Failure(o.reference + ": --align: " + prepared.error().message);
    return align::SequenceAligner(std::move(*prepared), o.align_sequence);
}

nlohmann::json alignment_summary(const align::SequenceAligner& a) {
    const align::AlignmentCounts& n = a.counts();
    return {{"method", std::string(align::method_name(a.reference().method))},
            {"chain", a.config().chain},
            {"allow_degenerate", a.config().allow_degenerate},
            {"converged", n.converged},
            {"degenerate_used", n.degenerate_used},
            {"fell_back", n.fell_back}};
}

double median_of(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t n = v.size();
    return n == 0 ? 0.0 : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// The paper's Table II: each stage's time per scan, in the order the stages first ran.
void print_stage_table(const std::vector<std::string>& order,
                       const std::map<std::string, std::vector<double>>& ms) {
    std::printf("%-18s %10s %10s\n", "stage", "median ms", "mean ms");
    double total = 0;
    for (const std::string& stage : order) {
        const std::vector<double>& v = ms.at(stage);
        double mean = 0;
        for (double x : v) mean += x;
        mean /= double(v.size());
        total += mean;
        std::printf("%-18s %10.1f %10.1f\n", stage.c_str(), median_of(v), mean);
    }
    std::printf("%-18s %10s %10.1f\n", "total", "", total);
}

int run_sequence(const SequenceOptions& o) {
    Progress progress;
    auto detector = make_detector(o.method, collect_settings(o.sets, o.config));
    if (!detector) throw Failure(detector.error().message);
    // Change mapping's settings before any file is read: a bad forest file fails at once.
    auto mapping =
        mapping_config(**detector, o.n_overlap, o.evidence, o.seen_in_place, o.retire_after);
    if (!mapping) throw Failure(mapping.error().message);
    const change_map::Config tracking = *mapping;
    progress.stage("reading " + o.reference);
    const PointCloud reference = load_reference(o.reference, o.method);
    if (std::string p = check_input(reference); !p.empty()) throw Failure(o.reference + ": " + p);
    const ScanInput in =
        o.bag.bag.empty() ? file_scan_input(o.scans, o.poses) : bag_scan_input(o.bag);
    const std::size_t count = in.labels.size();
    validate_scans(in, progress);

    // Methods that ray cast the reference (occupancy) build from each reference scan's sensor.
    std::vector<PointCloud> reference_scans;
    if (!o.reference_scans.empty()) {
        if (o.reference_poses.empty())
            throw Failure("--reference-scans needs --reference-poses (one pose per scan)");
        const ScanInput ref_in = file_scan_input(o.reference_scans, o.reference_poses);
        for (std::size_t k = 0; k < ref_in.labels.size(); ++k) {
            progress.stage("reading " + ref_in.labels[k]);
            const PointCloud c = ref_in.load(k);
            if (std::string p = check_input(c); !p.empty())
                throw Failure(ref_in.labels[k] + ": " + p);
            PointCloud moved = transform_to_origin(c, ref_in.poses[k], reference.origin);
            moved.sensor_pose = ref_in.poses[k];
            reference_scans.push_back(std::move(moved));
        }
    }

    RunContext ctx = progress.context(o.threads);
    progress.stage("building the " + o.method + " model");
    Stopwatch build_clock;
    OnlineDetector online(**detector);
    if (auto built = online.build(reference, reference_scans, ctx); !built)
        throw Failure(o.reference + ": " + built.error().message);
    SequenceChangeMap map(online, reference.origin);
    const double build_ms = build_clock.ms();
    if (o.align != "none") progress.stage("preparing the reference for --align " + o.align);
    Stopwatch prepare_clock;
    std::optional<align::SequenceAligner> aligner = make_aligner(o, reference, ctx);
    const double prepare_ms = prepare_clock.ms();

    StagedFolder staging(o.output);
    std::error_code ec;
    fs::create_directories(staging.path() / "scans", ec);
    if (ec) throw Failure(o.output + ": cannot create files there: " + ec.message());
    nlohmann::json per_scan = nlohmann::json::array();
    std::size_t total_points = 0, total_changed = 0;
    online.track_presence(tracking.max_seen_in_place < 1.0);
    ChangeTracker tracker(tracking, reference.origin);
    bool tracks = false;  // some scan reported clusters
    // Confirmations are appended here as they happen (and printed on stdout).
    std::FILE* log = std::fopen((staging.path() / "changes.log").c_str(), "w");
    if (!log) throw Failure(o.output + ": cannot create files there");
    std::vector<std::string> stage_order;
    std::map<std::string, std::vector<double>> stage_ms;
    Stopwatch run_clock;
    for (std::size_t i = 0; i < count; ++i) {
        progress.stage("scan " + std::to_string(i + 1) + " of " + std::to_string(count));
        const PointCloud scan = in.load(i);
        Eigen::Isometry3d pose = in.poses[i];
        std::optional<align::ScanAlignment> alignment;
        if (aligner) {
            auto a = aligner->next(scan, pose, ctx);
            if (!a) throw Failure(in.labels[i] + ": --align " + o.align + ": " + a.error().message);
            if (!a->used)
                std::fprintf(stderr, "mapdiff: %s: --align %s: %s; detected in the given pose\n",
                             in.labels[i].c_str(), o.align.c_str(), a->fallback.c_str());
            pose = a->pose;
            alignment = std::move(*a);
        }
        const PointCloud aligned = to_reference_frame(scan, pose, reference.origin);
        auto result = online.detect(aligned, ctx);
        if (!result) throw Failure(in.labels[i] + ": " + result.error().message);
        if (alignment)
            result->timings.insert(result->timings.begin(), {"align", alignment->result.time_ms});
        if (std::string p = check_result(*result, reference.size(), scan.size()); !p.empty())
            throw Failure(o.method + " broke its contract: " + p);
        map.add(aligned, *result, static_cast<std::uint32_t>(i));
        for (const StageTime& t : result->timings) {
            if (!stage_ms.count(t.stage)) stage_order.push_back(t.stage);
            stage_ms[t.stage].push_back(t.ms);
        }
        tracks = tracks || !result->clusters.empty();
        for (const auto& c : tracker.add(*result, aligned)) {
            const std::string line = tracker.describe(c, i);
            std::printf("%s\n", line.c_str());
            std::fflush(stdout);
            std::fprintf(log, "%s\n", line.c_str());
            std::fflush(log);
        }
        const std::string name = "scans/" + scan_name(i, in.extensions[i]);
        save_cloud(staging.path() / name, annotate_scan(scan, *result));
        per_scan.push_back(scan_json(in.labels[i], in.stamps[i], name, scan, *result));
        if (alignment) {
            per_scan.back()["alignment"] =
                alignment_json(alignment->result, aligner->reference().method);
            per_scan.back()["alignment"]["used"] = alignment->used;
            per_scan.back()["pose_used"] = pose_xyz_quat(pose);
        }
        total_points += scan.size();
        total_changed += result->scan_changed_count();
    }
    std::fclose(log);
    const PointCloud change_map = tracks ? tracker.cloud() : map.cloud();
    save_cloud(staging.path() / "change_map.ply", change_map);
    std::size_t map_changed = 0;
    for (std::uint8_t c : change_map.field("change")->as<std::uint8_t>()) map_changed += c;

    nlohmann::json summary{{"method", o.method},
                           {"parameters", parameters_json((*detector)->parameters())},
                           {"reference_file", o.reference},
                           {"reference_points", reference.size()},
                           {"scans_source", in.scans_source},
                           {"poses_file", in.poses_source},
                           {"scans", per_scan},
                           {"change_map",
                            {{"file", "change_map.ply"},
                             {"entries", change_map.size()},
                             {"entries_are", tracks         ? "members of confirmed change clusters"
                                             : map.voting() ? "voxel centres (votes)"
                                                            : "changed scan points"},
                             {"changed", map_changed}}},
                           {"totals",
                            {{"scans", count},
                             {"points", total_points},
                             {"changed", total_changed},
                             {"timings_ms", {{"build", build_ms}, {"scans", run_clock.ms()}}}}}};
    if (aligner) {
        summary["alignment"] = alignment_summary(*aligner);
        summary["totals"]["timings_ms"]["prepare_alignment"] = prepare_ms;
    }
    if (tracks) {
        summary["changes"] = {
            {"n_overlap", o.n_overlap},
            {"evidence_min", tracking.evidence_min},
            {"max_seen_in_place", tracking.max_seen_in_place},
            {"retire_after_scans", tracking.retire_after_scans},
            {"clusters_mapped", tracker.map().clusters.size()},
            {"clusters_retired", tracker.map().retired_total},
            {"members_kept",
             {{"points", tracker.member_points()}, {"voxel_indices", tracker.member_indices()}}},
            {"confirmed", confirmed_json(tracker)}};
        summary["change_map"]["confirmed_clusters"] = tracker.confirmed();
    }
    save_text(staging.path() / "summary.json", summary.dump(2) + "\n");
    staging.publish();
    std::fprintf(stderr, "%s: %zu scans, %zu of %zu points new; change map %zu of %zu %s\n",
                 o.method.c_str(), count, total_changed, total_points, map_changed,
                 change_map.size(), map.voting() ? "voxels changed" : "points");
    if (aligner) {
        const align::AlignmentCounts& n = aligner->counts();
        std::fprintf(stderr,
                     "--align %s: %d of %zu scans converged, %d degenerate used, %d detected in "
                     "the given pose\n",
                     o.align.c_str(), n.converged, count, n.degenerate_used, n.fell_back);
    }
    if (tracks)
        std::fprintf(stderr, "%s: %zu change clusters confirmed (n_overlap %d)\n", o.method.c_str(),
                     tracker.confirmed(), o.n_overlap);
    if (!stage_order.empty()) print_stage_table(stage_order, stage_ms);
    return 0;
}

}  // namespace

std::function<int()> add_sequence(CLI::App& app) {
    auto o = std::make_shared<SequenceOptions>();
    CLI::App* cmd = app.add_subcommand(
        "sequence", "detect changes over a posed scan sequence and accumulate a change map");
    cmd->add_option("--method", o->method, "method name (see `mapdiff methods`)")->required();
    cmd->add_option("--reference", o->reference, "reference cloud (world frame)")->required();
    auto* scans = cmd->add_option(
        "--scans", o->scans,
        "folder of scans (sorted by name) or a text file listing one path per line");
    auto* bag = cmd->add_option("--bag", o->bag.bag,
                                "ROS 1 bag: scans from --topic (sensor_msgs/PointCloud2)");
    scans->excludes(bag);
    auto* topic = cmd->add_option("--topic", o->bag.topic, "the bag's PointCloud2 topic");
    topic->needs(bag);
    auto* poses = cmd->add_option(
        "--poses", o->poses,
        "scan -> world poses: TUM (t x y z qx qy qz qw) or KITTI (3x4); one per scan, or with "
        "--bag matched to the scans by stamp (TUM)");
    auto* pose_topic = cmd->add_option(
        "--pose-topic", o->bag.pose_topic,
        "the bag's pose topic: geometry_msgs/PoseStamped, PoseWithCovarianceStamped, "
        "TransformStamped or nav_msgs/Odometry, matched to the scans by stamp");
    pose_topic->needs(bag)->excludes(poses);
    cmd->add_option("--pose-tolerance", o->bag.pose_tolerance_s,
                    "with --bag: seconds between a scan's stamp and the poses used for it "
                    "(interpolated between the poses around it, else the nearest)")
        ->capture_default_str()
        ->needs(bag);
    cmd->add_option("--output", o->output,
                    "folder: scans/NNNNNN.<ext>, change_map.ply, summary.json")
        ->required();
    cmd->add_option("--reference-scans", o->reference_scans,
                    "the scans the reference was merged from (folder or list), for methods that "
                    "ray cast each from its sensor (occupancy)");
    cmd->add_option("--reference-poses", o->reference_poses,
                    "one pose per reference scan (TUM or KITTI), with --reference-scans");
    cmd->add_option("--set", o->sets, "method parameter key=value (repeatable)");
    cmd->add_option("--config", o->config, "JSON file of method parameters");
    cmd->add_option("--align", o->align,
                    "align each scan to the reference first, from its given pose: icp, ndt, pf, "
                    "none (a scan whose alignment does not converge is detected in that pose)")
        ->check(CLI::IsMember({"icp", "ndt", "pf", "none"}))
        ->capture_default_str();
    cmd->add_option("--align-set", o->align_sets, "alignment parameter key=value (repeatable)");
    cmd->add_flag("--allow-degenerate", o->align_sequence.allow_degenerate,
                  "use a degenerate --align pose (aligned in the directions the scan determines, "
                  "the others from the given pose) instead of the given pose");
    cmd->add_flag("--align-chain", o->align_sequence.chain,
                  "start each scan's alignment from the given pose corrected by the last "
                  "converged alignment (learns a lasting localisation offset or drift)");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    cmd->add_option("--n-overlap", o->n_overlap,
                    "methods with clusters (occupancy): scans that must support a cluster")
        ->check(CLI::Range(1, 1000));
    cmd->add_option("--evidence", o->evidence,
                    "change mapping's evidence minimum (its score plus the best supporting score "
                    "of each supporting scan); default: occupancy's forest's saved one, else 0")
        ->check(CLI::Range(0.0, 1000.0));
    cmd->add_option("--seen-in-place", o->seen_in_place,
                    "change mapping: a disappearing cluster more than this share of whose members "
                    "earlier scans saw in place is not mapped (1: off); default: occupancy's "
                    "forest's saved one, else 1")
        ->check(CLI::Range(0.0, 1.0));
    cmd->add_option(
           "--retire-after", o->retire_after,
           "change mapping: a candidate cluster no cluster of its kind overlapped for this "
           "many scans is retired, no longer compared and its points dropped (bounds "
           "memory on long runs; 0: never, the default)")
        ->check(CLI::Range(0, 1000000));
    return [o] {
        if (o->bag.bag.empty() && (o->scans.empty() || o->poses.empty()))
            throw Failure("sequence: give --scans and --poses, or --bag with --topic");
        if (!o->bag.bag.empty()) require_bag_support(o->bag.bag);
        if (!o->bag.bag.empty() && o->bag.topic.empty())
            throw Failure("--bag " + o->bag.bag + ": give the PointCloud2 topic with --topic");
        if (!o->bag.bag.empty() && o->bag.pose_topic.empty() && o->poses.empty())
            throw Failure("--bag " + o->bag.bag + ": give --pose-topic or --poses");
        if (o->align == "none" && (!o->align_sets.empty() || o->align_sequence.allow_degenerate ||
                                   o->align_sequence.chain))
            throw Failure("--align-set, --allow-degenerate and --align-chain need --align");
        o->bag.poses_file = o->poses;
        return run_sequence(*o);
    };
}

}  // namespace mapdiff::cli
