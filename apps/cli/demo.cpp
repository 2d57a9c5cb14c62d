// mapdiff demo: the whole job on a built-in scene, no files needed.

#include <filesystem>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/eval/metrics.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/demo_scene.hpp"

namespace mapdiff::cli {

namespace {

struct DemoOptions {
    std::uint32_t seed = 1;
    std::string output_dir;
    std::vector<std::string> methods{"c2c", "xor", "xor-overlap"};
    int threads = 0;
};

// How many points of each box the method flagged (on the side where that box exists).
void print_objects(const sim::DemoScene& scene, const ChangeResult& r) {
    for (const auto& o : scene.objects) {
        if (o.change == sim::DemoObject::Change::None) continue;
        const bool added = o.change == sim::DemoObject::Change::Added;
        const PointCloud& cloud = added ? scene.scan : scene.reference;
        const auto& change = added ? r.scan_change : r.reference_change;
        std::size_t inside = 0, flagged = 0;
        for (std::size_t i = 0; i < cloud.size(); ++i) {
            const bool in = (cloud.points[i].array() >= o.box_min.array() - 0.02f).all() &&
                            (cloud.points[i].array() <= o.box_max.array() + 0.02f).all();
            inside += in;
            flagged += in && !change.empty() && change[i];
        }
        std::printf("    %-16s %5zu of %5zu points flagged %s\n", o.name.c_str(), flagged, inside,
                    added ? "new" : "gone");
    }
}

void print_scores(const char* side,
                  std::span<const std::uint8_t> predicted,
                  std::span<const std::uint8_t> truth) {
    auto c = confusion(predicted, truth);
    if (!c) return;
    const Metrics m = metrics(*c);
    std::printf(
        "    %-9s precision %.3f  recall %.3f  F1 %.3f  kappa %.3f  (tp %llu fp %llu fn %llu)\n",
        side, m.precision, m.recall, m.f1, m.kappa, static_cast<unsigned long long>(m.tp),
        static_cast<unsigned long long>(m.fp), static_cast<unsigned long long>(m.fn));
}

int run_demo(const DemoOptions& o) {
    sim::DemoSceneConfig config;
    config.seed = o.seed;
    const sim::DemoScene scene = sim::make_demo_scene(config);
    std::printf("mapdiff demo: a furnished 8 x 6 m room, %zu reference points, %zu scan points\n",
                scene.reference.size(), scene.scan.size());
    std::printf("  truth: a crate removed (%s), a box added (%s)\n", "0.6 x 0.6 x 0.5 m",
                "0.4 x 0.4 x 0.4 m");
    if (!o.output_dir.empty()) {
        std::filesystem::create_directories(o.output_dir);
        PointCloud ref = scene.reference, scan = scene.scan;
        ref.add_field("change", ScalarType::UInt8)
            .bytes.assign(
                reinterpret_cast<const std::byte*>(scene.reference_truth.data()),
                reinterpret_cast<const std::byte*>(scene.reference_truth.data()) + ref.size());
        scan.add_field("change", ScalarType::UInt8)
            .bytes.assign(
                reinterpret_cast<const std::byte*>(scene.scan_truth.data()),
                reinterpret_cast<const std::byte*>(scene.scan_truth.data()) + scan.size());
        save_cloud(o.output_dir + "/reference.ply", ref);
        save_cloud(o.output_dir + "/scan.ply", scan);
    }
    Progress progress;
    for (const std::string& name : o.methods) {
        auto detector = make_detector(name, {});
        if (!detector) throw Failure(detector.error().message);
        RunContext ctx = progress.context(o.threads);
        auto result = detect_change(**detector, scene.reference, scene.scan,
                                    Eigen::Isometry3d::Identity(), ctx);
        if (!result) throw Failure(name + ": " + result.error().message);
        double total_ms = 0;
        for (const auto& t : result->timings) total_ms += t.ms;
        std::printf("\n  %s: %zu scan points new, %zu reference points gone, %.1f ms\n",
                    name.c_str(), result->scan_changed_count(), result->reference_changed_count(),
                    total_ms);
        print_objects(scene, *result);
        print_scores("appeared", result->scan_change, scene.scan_truth);
        print_scores("removed", result->reference_change, scene.reference_truth);
        if (!o.output_dir.empty()) {
            save_cloud(o.output_dir + "/" + name + "_scan.ply", annotate_scan(scene.scan, *result));
            save_cloud(o.output_dir + "/" + name + "_removed.ply",
                       annotate_reference(scene.reference, *result));
        }
    }
    if (!o.output_dir.empty())
        std::printf("\n  wrote the clouds (truth in `change`) and results to %s\n",
                    o.output_dir.c_str());
    return 0;
}

}  // namespace

std::function<int()> add_demo(CLI::App& app) {
    auto o = std::make_shared<DemoOptions>();
    CLI::App* cmd = app.add_subcommand("demo", "run the change detectors on a built-in scene");
    cmd->add_option("--seed", o->seed, "scene seed")->capture_default_str();
    cmd->add_option("--output", o->output_dir, "also write the scene and results to this folder");
    cmd->add_option("--method", o->methods, "methods to run")->capture_default_str();
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)");
    return [o] { return run_demo(*o); };
}

}  // namespace mapdiff::cli
