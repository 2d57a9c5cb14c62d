// mapdiff sequence: one reference, many posed scans; per-scan results plus the accumulated
// change map (DESIGN.md "Contracts"). ndt-class votes over the sequence (its online mode); other
// methods' change map is the union of each scan's changed points in the reference frame.

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/methods/annotate.hpp"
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
    BagInputOptions bag;
    std::vector<std::string> sets;
    int threads = 0;
};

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

int run_sequence(const SequenceOptions& o) {
    Progress progress;
    auto detector = make_detector(o.method, collect_settings(o.sets, o.config));
    if (!detector) throw Failure(detector.error().message);
    progress.stage("reading " + o.reference);
    const PointCloud reference = load_reference(o.reference, o.method);
    if (std::string p = check_input(reference); !p.empty()) throw Failure(o.reference + ": " + p);
    const ScanInput in =
        o.bag.bag.empty() ? file_scan_input(o.scans, o.poses) : bag_scan_input(o.bag);
    const std::size_t count = in.labels.size();
    validate_scans(in, progress);

    RunContext ctx = progress.context(o.threads);
    progress.stage("building the " + o.method + " model");
    Stopwatch build_clock;
    OnlineDetector online(**detector);
    if (auto built = online.build(reference, ctx); !built)
        throw Failure(o.reference + ": " + built.error().message);
    SequenceChangeMap map(online, reference.origin);
    const double build_ms = build_clock.ms();

    StagedFolder staging(o.output);
    std::error_code ec;
    fs::create_directories(staging.path() / "scans", ec);
    if (ec) throw Failure(o.output + ": cannot create files there: " + ec.message());
    nlohmann::json per_scan = nlohmann::json::array();
    std::size_t total_points = 0, total_changed = 0;
    Stopwatch run_clock;
    for (std::size_t i = 0; i < count; ++i) {
        progress.stage("scan " + std::to_string(i + 1) + " of " + std::to_string(count));
        const PointCloud scan = in.load(i);
        const PointCloud aligned = to_reference_frame(scan, in.poses[i], reference.origin);
        auto result = online.detect(aligned, ctx);
        if (!result) throw Failure(in.labels[i] + ": " + result.error().message);
        if (std::string p = check_result(*result, reference.size(), scan.size()); !p.empty())
            throw Failure(o.method + " broke its contract: " + p);
        map.add(aligned, *result, static_cast<std::uint32_t>(i));
        const std::string name = "scans/" + scan_name(i, in.extensions[i]);
        save_cloud(staging.path() / name, annotate_scan(scan, *result));
        per_scan.push_back(scan_json(in.labels[i], in.stamps[i], name, scan, *result));
        total_points += scan.size();
        total_changed += result->scan_changed_count();
    }
    const PointCloud change_map = map.cloud();
    save_cloud(staging.path() / "change_map.ply", change_map);
    std::size_t map_changed = 0;
    for (std::uint8_t c : change_map.field("change")->as<std::uint8_t>()) map_changed += c;

    nlohmann::json summary{
        {"method", o.method},
        {"parameters", parameters_json((*detector)->parameters())},
        {"reference_file", o.reference},
        {"reference_points", reference.size()},
        {"scans_source", in.scans_source},
        {"poses_file", in.poses_source},
        {"scans", per_scan},
        {"change_map",
         {{"file", "change_map.ply"},
          {"entries", change_map.size()},
          {"entries_are", map.voting() ? "voxel centres (votes)" : "changed scan points"},
          {"changed", map_changed}}},
        {"totals",
         {{"scans", count},
          {"points", total_points},
          {"changed", total_changed},
          {"timings_ms", {{"build", build_ms}, {"scans", run_clock.ms()}}}}}};
    save_text(staging.path() / "summary.json", summary.dump(2) + "\n");
    staging.publish();
    std::fprintf(stderr, "%s: %zu scans, %zu of %zu points new; change map %zu of %zu %s\n",
                 o.method.c_str(), count, total_changed, total_points, map_changed,
                 change_map.size(), map.voting() ? "voxels changed" : "points");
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
    cmd->add_option("--set", o->sets, "method parameter key=value (repeatable)");
    cmd->add_option("--config", o->config, "JSON file of method parameters");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    return [o] {
        if (o->bag.bag.empty() && (o->scans.empty() || o->poses.empty()))
            throw Failure("sequence: give --scans and --poses, or --bag with --topic");
        if (!o->bag.bag.empty()) require_bag_support(o->bag.bag);
        if (!o->bag.bag.empty() && o->bag.topic.empty())
            throw Failure("--bag " + o->bag.bag + ": give the PointCloud2 topic with --topic");
        if (!o->bag.bag.empty() && o->bag.pose_topic.empty() && o->poses.empty())
            throw Failure("--bag " + o->bag.bag + ": give --pose-topic or --poses");
        o->bag.poses_file = o->poses;
        return run_sequence(*o);
    };
}

}  // namespace mapdiff::cli
