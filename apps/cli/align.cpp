// mapdiff align: the pose of a scan in the reference, with a fitness and a converged flag.

#include <cstdio>
#include <nlohmann/json.hpp>

#include "align_options.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/io/pose_io.hpp"

namespace mapdiff::cli {

namespace {

struct AlignOptions {
    std::string reference, scan, initial, method = "icp", output_pose, config;
    std::vector<std::string> sets;
    int threads = 0;
    bool json = false, allow_unconverged = false, allow_degenerate = false;
};

std::string matrix_text(const Eigen::Isometry3d& pose) {
    std::string out;
    char line[160];
    for (int i = 0; i < 4; ++i) {
        std::snprintf(line, sizeof line, "%.9f %.9f %.9f %.9f\n", pose.matrix()(i, 0),
                      pose.matrix()(i, 1), pose.matrix()(i, 2), pose.matrix()(i, 3));
        out.append(line);
    }
    return out;
}

int run_align(const AlignOptions& o) {
    Progress progress;
    auto method = align::parse_method(o.method);
    if (!method) throw Failure("--method: " + method.error().message);
    const align::AlignConfig cfg = align_config(collect_settings(o.sets, o.config));
    Eigen::Isometry3d initial = Eigen::Isometry3d::Identity();
    if (!o.initial.empty()) {
        auto parsed = io::parse_pose(o.initial);
        if (!parsed) throw Failure("--initial: " + parsed.error().message);
        initial = *parsed;
    }
    progress.stage("reading " + o.reference);
    const PointCloud reference = load_cloud(o.reference);
    progress.stage("reading " + o.scan);
    const PointCloud scan = load_cloud(o.scan);
    auto result = align::align(reference, scan, initial, *method, cfg, progress.context(o.threads));
    if (!result) throw Failure(result.error().message);
    const nlohmann::json j = alignment_json(*result, *method);
    if (o.json) {
        std::printf("%s\n", j.dump(2).c_str());
    } else {
        std::printf("%s", matrix_text(result->pose).c_str());
        const auto& v = j["pose_xyz_quat"];
        std::printf("%.9f %.9f %.9f %.9f %.9f %.9f %.9f\n", v[0].get<double>(), v[1].get<double>(),
                    v[2].get<double>(), v[3].get<double>(), v[4].get<double>(), v[5].get<double>(),
                    v[6].get<double>());
        std::printf("fitness %.4f rmse_m %.4f converged %s iterations %d time_ms %.1f\n",
                    result->fitness, result->rmse_m, result->converged ? "true" : "false",
                    result->iterations, result->time_ms);
        const align::Constraint& c = result->constraint;
        std::printf("information %.4f %.4f %.4f %.4f %.4f %.4f condition %.1f degenerate %s%s%s\n",
                    c.information(0), c.information(1), c.information(2), c.information(3),
                    c.information(4), c.information(5), c.condition,
                    result->degenerate ? "true" : "false",
                    c.weak.empty() ? "" : " weak: ", c.weak.c_str());
    }
    if (std::string refusal = alignment_refusal(*result, o.allow_unconverged, o.allow_degenerate,
                                                "use the pose anyway");
        !refusal.empty())
        throw Failure("align: " + refusal);
    if (!o.output_pose.empty()) save_text(o.output_pose, matrix_text(result->pose));
    return 0;
}

}  // namespace

std::function<int()> add_align(CLI::App& app) {
    auto o = std::make_shared<AlignOptions>();
    CLI::App* cmd = app.add_subcommand("align", "the pose of a scan in the reference");
    cmd->add_option("--reference", o->reference, "reference cloud")->required();
    cmd->add_option("--scan", o->scan, "scan to align")->required();
    cmd->add_option("--initial", o->initial,
                    "initial scan -> reference pose: 'x y z qx qy qz qw' or a 4x4 matrix file");
    cmd->add_option("--method", o->method, "icp, ndt or pf (particle filter, then NDT)")
        ->check(CLI::IsMember({"icp", "ndt", "pf"}));
    cmd->add_option("--set", o->sets, "alignment parameter key=value (repeatable)");
    cmd->add_option("--config", o->config, "JSON file of alignment parameters");
    cmd->add_option("--output-pose", o->output_pose, "write the pose as a 4x4 matrix file");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    cmd->add_flag("--json", o->json, "print the result as JSON");
    cmd->add_flag("--allow-unconverged", o->allow_unconverged,
                  "exit 0 and write the pose even when alignment did not converge");
    cmd->add_flag("--allow-degenerate", o->allow_degenerate,
                  "accept a degenerate pose (aligned in the directions the scan determines, the "
                  "others from --initial)");
    return [o] { return run_align(*o); };
}

}  // namespace mapdiff::cli
