// mapdiff sequence: one reference, many posed scans; per-scan results plus the accumulated
// change map (DESIGN.md "Contracts"). ndt-class votes over the sequence (its online mode); a
// method that reports clusters (occupancy) maps them over the sortie (change_tracker.hpp): its
// change map is the confirmed clusters, each printed as it is confirmed; other methods' change
// map is the union of each scan's changed points in the reference frame. The per-stage timing
// table (median and mean ms per scan) is printed at the end.

#include <algorithm>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>

#include "change_tracker.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/trajectory_io.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/registry.hpp"
#include "online.hpp"
#include "report.hpp"
#include "staging.hpp"

namespace mapdiff::cli {

namespace fs = std::filesystem;

namespace {

struct SequenceOptions {
    std::string method, reference, scans, poses, output, config;
    std::string reference_scans, reference_poses;  // optional: the scans the reference was made of
    std::vector<std::string> sets;
    int threads = 0;
    int n_overlap = 2;
};

// A folder: its files with a point-cloud extension, sorted by name. Otherwise a text file with
// one path per line ('#' comments), relative paths taken from the list file's folder.
std::vector<fs::path> list_scans(const fs::path& where) {
    std::vector<fs::path> scans;
    std::error_code ec;
    if (fs::is_directory(where, ec)) {
        for (const auto& entry : fs::directory_iterator(where, ec))
            if (entry.is_regular_file() &&
                io::format_from_path(entry.path()) != io::Format::Unknown)
                scans.push_back(entry.path());
        std::sort(scans.begin(), scans.end());
        if (scans.empty()) throw Failure(where.string() + ": no point-cloud files in the folder");
        return scans;
    }
    auto text = io::read_file(where);
    if (!text) throw Failure(text.error().message);
    std::size_t at = 0;
    while (at < text->size()) {
        std::size_t end = std::min(text->find('\n', at), text->size());
        std::string line = text->substr(at, end - at);
        at = end + 1;
        line.erase(0, line.find_first_not_of(" \t"));
        line.erase(line.find_last_not_of(" \t\r") + 1);
        if (line.empty() || line[0] == '#') continue;
        fs::path p(line);
        scans.push_back(p.is_absolute() ? p : where.parent_path() / p);
    }
    if (scans.empty()) throw Failure(where.string() + ": the scan list names no files");
    return scans;
}

// KITTI .bin holds only x y z intensity, so annotated scans from it are written as PLY.
std::string output_extension(const fs::path& scan) {
    return io::format_from_path(scan) == io::Format::KittiBin ? ".ply" : scan.extension().string();
}

std::string scan_name(std::size_t i, const fs::path& scan) {
    char digits[24];
    std::snprintf(digits, sizeof digits, "%06zu", i);
    return std::string(digits).append(output_extension(scan));
}

// Reads every scan once so that a bad file fails before anything is written.
void validate_scans(const std::vector<fs::path>& scans, Progress& progress) {
    for (const auto& s : scans) {
        progress.stage("checking " + s.string());
        const PointCloud scan = load_cloud(s);
        if (std::string p = check_input(scan); !p.empty()) throw Failure(s.string() + ": " + p);
    }
}

// Accumulates the change map: votes for ndt-class with voting (held by the OnlineDetector),
// else changed points.
class ChangeMap {
  public:
    ChangeMap(const OnlineDetector& online, const PointCloud& reference)
        : online_(online), origin_(reference.origin) {}
    bool voting() const { return online_.voting(); }

    void add_points(const PointCloud& aligned, const ChangeResult& r, std::uint32_t scan) {
        for (std::size_t i = 0; i < aligned.size(); ++i)
            if (r.scan_change[i]) {
                points_.push_back(aligned.points[i]);
                scores_.push_back(r.scan_score[i]);
                scan_ids_.push_back(scan);
            }
    }
    PointCloud cloud() const { return voting() ? vote_cloud() : point_cloud(); }

  private:
    PointCloud point_cloud() const;
    PointCloud vote_cloud() const;
    const OnlineDetector& online_;
    Eigen::Vector3d origin_;
    std::vector<Eigen::Vector3f> points_;
    std::vector<float> scores_;
    std::vector<std::uint32_t> scan_ids_;
};

template <class T>
void fill(PointCloud& cloud, const std::string& name, const std::vector<T>& values) {
    auto dst = cloud.add_field(name, scalar_type_of<T>()).template as<T>();
    std::copy(values.begin(), values.end(), dst.begin());
}

PointCloud ChangeMap::point_cloud() const {
    PointCloud out;
    out.origin = origin_;
    out.points = points_;
    out.width = static_cast<std::uint32_t>(points_.size());
    fill(out, "change", std::vector<std::uint8_t>(points_.size(), 1));
    fill(out, "score", scores_);
    fill(out, "scan", scan_ids_);
    return out;
}

// One entry per voxel with votes either way: votes_new, votes_gone, change (1 where either
// reaches vote_threshold) and gone (1 where the gone votes do).
PointCloud ChangeMap::vote_cloud() const {
    const ndt_class::VoteGrid& votes = *online_.votes();
    VoxelMap<std::pair<float, float>> merged(votes.appeared.voxel_size_m());
    for (std::size_t i = 0; i < votes.appeared.size(); ++i)
        merged[votes.appeared.keys()[i]].first = votes.appeared.cells()[i];
    for (std::size_t i = 0; i < votes.gone.size(); ++i)
        merged[votes.gone.keys()[i]].second = votes.gone.cells()[i];
    PointCloud out;
    out.origin = origin_;
    const auto s = static_cast<float>(merged.voxel_size_m());
    const auto t = static_cast<float>(online_.class_config().vote_threshold);
    std::vector<float> v_new, v_gone;
    std::vector<std::uint8_t> change, gone;
    for (std::size_t i = 0; i < merged.size(); ++i) {
        const auto [a, g] = merged.cells()[i];
        out.points.push_back(voxel_center(merged.keys()[i], s));
        v_new.push_back(a);
        v_gone.push_back(g);
        change.push_back(a >= t || g >= t);
        gone.push_back(g >= t);
    }
    out.width = static_cast<std::uint32_t>(out.points.size());
    fill(out, "change", change);
    fill(out, "votes_new", v_new);
    fill(out, "votes_gone", v_gone);
    fill(out, "gone", gone);
    return out;
}

nlohmann::json scan_json(const fs::path& file,
                         const std::string& out,
                         const PointCloud& scan,
                         const ChangeResult& r) {
    nlohmann::json j{{"file", file.string()},
                     {"output", out},
                     {"points", scan.size()},
                     {"nonfinite_points", count_nonfinite(scan)},
                     {"changed", r.scan_changed_count()}};
    if (!r.reference_change.empty()) j["reference_changed"] = r.reference_changed_count();
    nlohmann::json timings = nlohmann::json::object();
    for (const StageTime& t : r.timings) timings[t.stage] = t.ms;
    j["timings_ms"] = timings;
    return j;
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
    progress.stage("reading " + o.reference);
    const PointCloud reference = load_reference(o.reference, o.method);
    if (std::string p = check_input(reference); !p.empty()) throw Failure(o.reference + ": " + p);
    const std::vector<fs::path> scans = list_scans(o.scans);
    auto poses = io::read_trajectory(o.poses);
    if (!poses) throw Failure(poses.error().message);
    if (poses->size() != scans.size())
        throw Failure(o.poses + ": " + std::to_string(poses->size()) + " poses for " +
                      std::to_string(scans.size()) + " scans in " + o.scans);
    validate_scans(scans, progress);

    // Methods that ray cast the reference (occupancy) build from each reference scan's sensor.
    std::vector<PointCloud> reference_scans;
    if (!o.reference_scans.empty()) {
        if (o.reference_poses.empty())
            throw Failure("--reference-scans needs --reference-poses (one pose per scan)");
        const std::vector<fs::path> files = list_scans(o.reference_scans);
        auto ref_poses = io::read_trajectory(o.reference_poses);
        if (!ref_poses) throw Failure(ref_poses.error().message);
        if (ref_poses->size() != files.size())
            throw Failure(o.reference_poses + ": " + std::to_string(ref_poses->size()) +
                          " poses for " + std::to_string(files.size()) + " reference scans");
        for (std::size_t k = 0; k < files.size(); ++k) {
            progress.stage("reading " + files[k].string());
            const PointCloud c = load_cloud(files[k]);
            if (std::string p = check_input(c); !p.empty())
                throw Failure(files[k].string() + ": " + p);
            PointCloud moved = transform_to_origin(c, (*ref_poses)[k].pose, reference.origin);
            moved.sensor_pose = (*ref_poses)[k].pose;
            reference_scans.push_back(std::move(moved));
        }
    }

    RunContext ctx = progress.context(o.threads);
    progress.stage("building the " + o.method + " model");
    Stopwatch build_clock;
    OnlineDetector online(**detector);
    if (auto built = online.build(reference, reference_scans, ctx); !built)
        throw Failure(o.reference + ": " + built.error().message);
    ChangeMap map(online, reference);
    const double build_ms = build_clock.ms();

    StagedFolder staging(o.output);
    std::error_code ec;
    fs::create_directories(staging.path() / "scans", ec);
    if (ec) throw Failure(o.output + ": cannot create files there: " + ec.message());
    nlohmann::json per_scan = nlohmann::json::array();
    std::size_t total_points = 0, total_changed = 0;
    change_map::Config tracking;
    tracking.n_overlap = o.n_overlap;
    ChangeTracker tracker(tracking, reference.origin);
    bool tracks = false;  // some scan reported clusters
    // Confirmations are appended here as they happen (and printed on stdout).
    std::FILE* log = std::fopen((staging.path() / "changes.log").c_str(), "w");
    if (!log) throw Failure(o.output + ": cannot create files there");
    std::vector<std::string> stage_order;
    std::map<std::string, std::vector<double>> stage_ms;
    Stopwatch run_clock;
    for (std::size_t i = 0; i < scans.size(); ++i) {
        progress.stage("scan " + std::to_string(i + 1) + " of " + std::to_string(scans.size()));
        const PointCloud scan = load_cloud(scans[i]);
        PointCloud aligned = transform_to_origin(scan, (*poses)[i].pose, reference.origin);
        // A scan without a sensor pose was taken at its frame's origin (methods casting rays).
        if (!scan.sensor_pose) aligned.sensor_pose = (*poses)[i].pose;
        auto result = online.detect(aligned, ctx);
        if (!result) throw Failure(scans[i].string() + ": " + result.error().message);
        if (std::string p = check_result(*result, reference.size(), scan.size()); !p.empty())
            throw Failure(o.method + " broke its contract: " + p);
        if (!map.voting()) map.add_points(aligned, *result, static_cast<std::uint32_t>(i));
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
        const std::string name = "scans/" + scan_name(i, scans[i]);
        save_cloud(staging.path() / name, annotate_scan(scan, *result));
        per_scan.push_back(scan_json(scans[i], name, scan, *result));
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
                           {"poses_file", o.poses},
                           {"scans", per_scan},
                           {"change_map",
                            {{"file", "change_map.ply"},
                             {"entries", change_map.size()},
                             {"entries_are", tracks         ? "members of confirmed change clusters"
                                             : map.voting() ? "voxel centres (votes)"
                                                            : "changed scan points"},
                             {"changed", map_changed}}},
                           {"totals",
                            {{"scans", scans.size()},
                             {"points", total_points},
                             {"changed", total_changed},
                             {"timings_ms", {{"build", build_ms}, {"scans", run_clock.ms()}}}}}};
    if (tracks) {
        summary["changes"] = {{"n_overlap", o.n_overlap}, {"confirmed", tracker.json()}};
        summary["change_map"]["confirmed_clusters"] = tracker.confirmed();
    }
    save_text(staging.path() / "summary.json", summary.dump(2) + "\n");
    staging.publish();
    std::fprintf(stderr, "%s: %zu scans, %zu of %zu points new; change map %zu of %zu %s\n",
                 o.method.c_str(), scans.size(), total_changed, total_points, map_changed,
                 change_map.size(), map.voting() ? "voxels changed" : "points");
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
    cmd->add_option("--scans", o->scans,
                    "folder of scans (sorted by name) or a text file listing one path per line")
        ->required();
    cmd->add_option("--poses", o->poses,
                    "one scan -> world pose per scan: TUM (t x y z qx qy qz qw) or KITTI (3x4)")
        ->required();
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
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    cmd->add_option("--n-overlap", o->n_overlap,
                    "methods with clusters (occupancy): scans that must support a cluster")
        ->check(CLI::Range(1, 1000));
    return [o] { return run_sequence(*o); };
}

}  // namespace mapdiff::cli
