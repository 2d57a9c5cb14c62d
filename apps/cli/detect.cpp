// mapdiff detect: the main job on the user's files.

#include <nlohmann/json.hpp>
#include <optional>

#include "align_options.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/octomap_io.hpp"
#include "mapdiff/io/pose_io.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/registry.hpp"
#include "report.hpp"

namespace mapdiff::cli {

namespace {

struct DetectOptions {
    std::string method;
    std::vector<std::string> references;
    std::string model;       // a model file instead of the references
    std::string save_model;  // write the built model here
    std::string scan;
    std::string scan_pose;
    std::string align = "none";  // icp, ndt, pf: refine scan_pose against the reference first
    std::vector<std::string> align_sets;
    bool allow_unconverged = false;
    bool allow_degenerate = false;
    std::string cores;
    std::vector<std::string> sets;
    std::string config;
    std::string output;
    std::string removed;
    std::string report;
    int threads = 0;
};

// The reference files as read, and merged into one cloud (the first file's origin). An OctoMap
// reads with its free leaves for a method that uses free space (load_reference).
struct References {
    std::vector<PointCloud> clouds;  // one per file when there are several
    PointCloud merged;
};

References load_references(const std::vector<std::string>& paths,
                           const std::string& method,
                           Progress& progress) {
    References refs;
    for (const auto& p : paths) {
        progress.stage("reading " + p);
        if (paths.size() > 1 && io::is_octomap_path(p))
            throw Failure(p + ": an OctoMap reference cannot be merged with others");
        refs.clouds.push_back(load_reference(p, method));
    }
    if (refs.clouds.size() == 1) {
        refs.merged = std::move(refs.clouds.front());
        refs.clouds.clear();
        return refs;
    }
    std::vector<std::string> dropped;
    refs.merged = concatenate(refs.clouds, &dropped);
    for (const auto& name : dropped)
        std::fprintf(stderr,
                     "mapdiff: reference field '%s' is not in every reference file; "
                     "not carried into --removed\n",
                     name.c_str());
    return refs;
}

// Several references for a method that casts rays from each scan's own sensor (occupancy): the
// scans as Detector::build_from_scans takes them, each with its sensor pose, in one origin.
std::vector<PointCloud> reference_scans(const std::vector<std::string>& paths,
                                        const References& refs,
                                        const Detector& detector) {
    std::vector<PointCloud> scans;
    for (std::size_t k = 0; k < refs.clouds.size(); ++k) {
        const PointCloud& c = refs.clouds[k];
        if (!c.sensor_pose)
            throw Failure(paths[k] + ": no sensor pose (PCD VIEWPOINT, PLY viewpoint); method " +
                          std::string(detector.name()) +
                          " casts each of several references from its own sensor");
        if (std::string p = check_input(c); !p.empty()) throw Failure(paths[k] + ": " + p);
        scans.push_back(transform_to_origin(c, Eigen::Isometry3d::Identity(), refs.merged.origin));
    }
    return scans;
}

bool builds_per_reference(const Detector& detector, const DetectOptions& o) {
    return o.model.empty() && o.references.size() > 1 && detector.builds_from_scans();
}

// The options a model file cannot serve: it keeps each reference point's cell, not the points.
void check_model_options(const DetectOptions& o) {
    if (o.model.empty() == o.references.empty())
        throw Failure("give either --reference or --model");
    if (o.model.empty()) return;
    if (!o.removed.empty())
        throw Failure(
            "--removed needs the reference points, which model files do not keep "
            "(only each point's cell): give --reference instead of --model");
    if (o.align != "none") throw Failure("--align needs the reference points: give --reference");
    if (!o.save_model.empty()) throw Failure("--save-model with --model: the model exists already");
}

// With --model, --save-model or several references cast one by one the model is made here,
// else detect_change builds it.
std::shared_ptr<const Model> make_model(const Detector& detector,
                                        const DetectOptions& o,
                                        const References& refs,
                                        const RunContext& ctx,
                                        std::vector<StageTime>& timings) {
    Stopwatch clock;
    if (!o.model.empty()) {
        auto loaded = detector.load_model(o.model);
        if (!loaded) throw Failure(loaded.error().message);
        timings.push_back({"load_model", clock.ms()});
        return *loaded;
    }
    const bool per_reference = builds_per_reference(detector, o);
    if (o.save_model.empty() && !per_reference) return nullptr;
    auto built = per_reference
                     ? detector.build_from_scans(reference_scans(o.references, refs, detector), ctx)
                     : detector.build(refs.merged, ctx);
    const std::string name = o.references.size() == 1 ? o.references[0] : "references";
    if (!built) throw Failure(name + ": " + built.error().message);
    timings.push_back({"build", clock.ms()});
    return *built;
}

// Where every file of this run is, as absolute paths, so that `mapdiff report` and `mapdiff render`
// find them from the report alone, whatever folder they run in.
nlohmann::json files_json(const DetectOptions& o) {
    auto absolute = [](const std::string& p) { return std::filesystem::absolute(p).string(); };
    nlohmann::json files{{"scan", absolute(o.scan)}, {"output", absolute(o.output)}};
    nlohmann::json references = nlohmann::json::array();
    for (const auto& r : o.references) references.push_back(absolute(r));
    if (!o.references.empty()) files["references"] = references;
    if (!o.removed.empty()) files["removed"] = absolute(o.removed);
    if (!o.model.empty()) files["model"] = absolute(o.model);
    return files;
}

// The scan -> reference pose used (after --align), as 4 rows of 4.
nlohmann::json pose_json(const Eigen::Isometry3d& pose) {
    nlohmann::json rows = nlohmann::json::array();
    for (int r = 0; r < 4; ++r) rows.push_back({pose(r, 0), pose(r, 1), pose(r, 2), pose(r, 3)});
    return rows;
}

int run_detect(const DetectOptions& o) {
    Progress progress;
    check_model_options(o);
    auto detector = make_detector(o.method, collect_settings(o.sets, o.config));
    if (!detector) throw Failure(detector.error().message);

    const References refs =
        o.references.empty() ? References{} : load_references(o.references, o.method, progress);
    const PointCloud& reference = refs.merged;
    progress.stage("reading " + o.scan);
    const PointCloud scan = load_cloud(o.scan);
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    if (!o.scan_pose.empty()) {
        auto parsed = io::parse_pose(o.scan_pose);
        if (!parsed) throw Failure("--scan-pose: " + parsed.error().message);
        pose = *parsed;
    }
    const std::string ref_name = o.references.size() == 1 ? o.references[0] : "references";
    if (o.model.empty())
        if (std::string p = check_input(reference); !p.empty()) throw Failure(ref_name + ": " + p);
    if (std::string p = check_input(scan); !p.empty()) throw Failure(o.scan + ": " + p);
    std::optional<PointCloud> cores;
    if (!o.cores.empty()) {
        progress.stage("reading " + o.cores);
        cores = load_cloud(o.cores);
        if (std::string p = check_input(*cores); !p.empty()) throw Failure(o.cores + ": " + p);
    }
    if (std::size_t bad = count_nonfinite(scan))
        std::fprintf(stderr, "mapdiff: %s: %zu non-finite points kept in place, marked unchanged\n",
                     o.scan.c_str(), bad);

    RunContext ctx = progress.context(o.threads);
    std::optional<nlohmann::json> alignment;
    if (o.align != "none") {
        progress.stage("aligning with " + o.align);
        const auto method = align::parse_method(o.align);
        if (!method) throw Failure("--align: " + method.error().message);
        auto prepared =
            align::prepare_reference(alignment_target(reference), *method,
                                     align_config(collect_settings(o.align_sets, "")), ctx);
        if (!prepared) throw Failure(ref_name + ": " + prepared.error().message);
        auto aligned = align::align(*prepared, scan, pose, ctx);
        if (!aligned) throw Failure(o.scan + ": " + aligned.error().message);
        if (std::string refusal = alignment_refusal(*aligned, o.allow_unconverged,
                                                    o.allow_degenerate, "detect anyway");
            !refusal.empty())
            throw Failure("--align " + o.align + ": " + refusal);
        pose = aligned->pose;
        alignment = alignment_json(*aligned, *method);
    }
    progress.stage("detecting with " + o.method);
    std::vector<StageTime> model_timings;
    const auto model = make_model(**detector, o, refs, ctx, model_timings);
    const PointCloud* core_points = cores ? &*cores : nullptr;
    auto result = model ? detect_with_model(**detector, *model, reference.size(), scan, pose, ctx,
                                            core_points)
                        : detect_change(**detector, reference, scan, pose, ctx, core_points);
    if (!result) throw Failure(o.method + ": " + result.error().message);
    result->timings.insert(result->timings.begin(), model_timings.begin(), model_timings.end());
    if (!o.removed.empty() && result->reference_change.empty()) {
        // m3c2 measures a symmetric distance at core points: it has no "gone" set at all.
        bool has_switch = false;
        for (const ParamInfo& p : (*detector)->parameters()) has_switch |= p.key == "removed";
        throw Failure("--removed: method " + o.method + " computed no reference side" +
                      (has_switch ? " (removed=false?)"
                                  : " (it has none: it reports at the scan or core points only)"));
    }

    progress.stage("writing");
    // Everything is computed before the first file is written, and each file is written
    // atomically, so a failure leaves no partial output.
    Stopwatch write_clock;
    if (!o.save_model.empty())  // first: a method without model files fails before any output
        if (auto saved = (*detector)->save_model(*model, o.save_model); !saved)
            throw Failure(saved.error().message);
    save_cloud(o.output, annotate_scan(scan, *result));
    if (!o.removed.empty()) save_cloud(o.removed, annotate_reference(reference, *result));
    result->timings.push_back({"write", write_clock.ms()});

    nlohmann::json report = detection_report(**detector, reference, scan, *result);
    if (o.model.empty()) {
        report["reference_files"] = o.references;
    } else {
        report["model_file"] = o.model;
        report.erase("reference_points");
    }
    if (!o.save_model.empty()) report["saved_model_file"] = o.save_model;
    report["scan_file"] = o.scan;
    if (alignment) report["alignment"] = *alignment;
    report["scan_pose"] = pose_json(pose);
    report["files"] = files_json(o);
    if (!o.report.empty()) save_text(o.report, report.dump(2) + "\n");
    print_summary(stderr, report);
    return 0;
}

}  // namespace

std::function<int()> add_detect(CLI::App& app) {
    auto o = std::make_shared<DetectOptions>();
    CLI::App* cmd =
        app.add_subcommand("detect", "find what changed between a reference and a scan");
    cmd->add_option("--method", o->method, "method name (see `mapdiff methods`)")->required();
    cmd->add_option("--reference", o->references,
                    "reference cloud; repeat to merge several (occupancy: casts each from its own "
                    "sensor pose)");
    cmd->add_option(
        "--model", o->model,
        "a model file (from --save-model) instead of --reference (NDT methods, gmm-sdp)");
    cmd->add_option("--save-model", o->save_model,
                    "also write the model built from the reference (NDT methods, gmm-sdp)");
    cmd->add_option("--scan", o->scan, "the new scan")->required();
    cmd->add_option("--scan-pose", o->scan_pose,
                    "scan -> reference pose: 'x y z qx qy qz qw' or a file with a 4x4 matrix");
    cmd->add_option("--cores", o->cores,
                    "points to report at instead of the scan's (methods that take core points: "
                    "m3c2); in the scan's frame");
    cmd->add_option("--set", o->sets, "method parameter key=value (repeatable)");
    cmd->add_option("--config", o->config, "JSON file of method parameters");
    cmd->add_option("--output", o->output, "scan points with change and score fields")->required();
    cmd->add_option("--removed", o->removed, "reference points with change = 1 where gone");
    cmd->add_option("--report", o->report, "JSON report: parameters, counts, timings");
    cmd->add_option("--align", o->align,
                    "align the scan first (from --scan-pose): icp, ndt, pf, none")
        ->check(CLI::IsMember({"icp", "ndt", "pf", "none"}));
    cmd->add_option("--align-set", o->align_sets, "alignment parameter key=value (repeatable)");
    cmd->add_flag("--allow-unconverged", o->allow_unconverged,
                  "detect even when --align did not converge");
    cmd->add_flag("--allow-degenerate", o->allow_degenerate,
                  "detect with a degenerate --align pose (aligned in the directions the scan "
                  "determines, the others from --scan-pose)");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    return [o] { return run_detect(*o); };
}

}  // namespace mapdiff::cli
