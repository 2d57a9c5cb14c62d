// mapdiff demo: the whole job on a built-in scene, no files needed.

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/eval/metrics.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/demo_scene.hpp"
#include "mapdiff/sim/scenario.hpp"
#include "staging.hpp"

namespace mapdiff::cli {

namespace {

struct DemoOptions {
    std::uint32_t seed = 1;
    std::string output_dir;
    std::vector<std::string> methods{"all"};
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
        std::printf("    %-20s %5zu of %5zu points flagged %s\n", o.name.c_str(), flagged, inside,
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

// "all" (the default) stands for every registered method, in the registry's order.
std::vector<std::string> demo_methods(const std::vector<std::string>& given) {
    std::vector<std::string> out;
    for (const std::string& name : given) {
        if (name != "all") {
            out.push_back(name);
            continue;
        }
        for (const MethodEntry& m : method_registry()) out.push_back(m.name);
    }
    return out;
}

double total_ms(const ChangeResult& r) {
    double ms = 0;
    for (const auto& t : r.timings) ms += t.ms;
    return ms;
}

void save_truth_clouds(const sim::DemoScene& scene, const std::filesystem::path& dir) {
    PointCloud ref = scene.reference, scan = scene.scan;
    auto put = [](PointCloud& c, const std::vector<std::uint8_t>& truth) {
        const auto* b = reinterpret_cast<const std::byte*>(truth.data());
        c.add_field("change", ScalarType::UInt8).bytes.assign(b, b + c.size());
    };
    put(ref, scene.reference_truth);
    put(scan, scene.scan_truth);
    save_cloud(dir / "reference.ply", ref);
    save_cloud(dir / "scan.ply", scan);
}

// A point method on the room: the scan as it is (already in the reference frame).
void run_on_room(const sim::DemoScene& scene,
                 const std::string& name,
                 const Detector& detector,
                 const RunContext& ctx,
                 const std::filesystem::path* dir) {
    auto result =
        detect_change(detector, scene.reference, scene.scan, Eigen::Isometry3d::Identity(), ctx);
    if (!result) throw Failure(name + ": " + result.error().message);
    std::printf("\n  %s: %zu scan points new, %zu reference points gone, %.1f ms\n", name.c_str(),
                result->scan_changed_count(), result->reference_changed_count(), total_ms(*result));
    print_objects(scene, *result);
    print_scores("appeared", result->scan_change, scene.scan_truth);
    print_scores("removed", result->reference_change, scene.reference_truth);
    if (!dir) return;
    save_cloud(*dir / (name + "_scan.ply"), annotate_scan(scene.scan, *result));
    if (!result->reference_change.empty())  // m3c2 has no gone side
        save_cloud(*dir / (name + "_removed.ply"), annotate_reference(scene.reference, *result));
}

// A method that casts every beam from its sensor (Detector::builds_from_scans) cannot run on
// the room, whose points were sampled on the surfaces with no sensor. It runs on the simulated
// office instead: the map from the reference sweep, then each scan from the pose a localiser
// estimated, as `mapdiff bench` does; scored against the scans' exact truth.
void run_on_office(const sim::Simulation& s,
                   const std::string& name,
                   const Detector& detector,
                   const RunContext& ctx,
                   const std::filesystem::path* dir) {
    Stopwatch build_clock;
    OnlineDetector online(detector);
    if (auto built = online.build(s.reference, sim::station_scans(s), ctx); !built)
        throw Failure(name + ": office reference: " + built.error().message);
    const double build_ms = build_clock.ms();
    std::vector<std::uint8_t> predicted, truth;
    std::vector<std::size_t> flagged(s.objects.size()), seen(s.objects.size());
    std::size_t new_points = 0, gone = 0;
    double detect_ms = 0;
    for (std::size_t i = 0; i < s.scans.size(); ++i) {
        const sim::SimulatedScan& scan = s.scans[i];
        const PointCloud aligned =
            to_reference_frame(scan.cloud, scan.estimated_pose, s.reference.origin);
        auto result = online.detect(aligned, ctx);
        if (!result)
            throw Failure(name + ": office scan " + std::to_string(i) + ": " +
                          result.error().message);
        detect_ms += total_ms(*result);
        new_points += result->scan_changed_count();
        gone += result->reference_changed_count();
        const std::vector<std::uint8_t> labels = sim::change_labels(scan.cloud);
        predicted.insert(predicted.end(), result->scan_change.begin(), result->scan_change.end());
        truth.insert(truth.end(), labels.begin(), labels.end());
        const Field* id = scan.cloud.field("object_id");
        for (std::size_t p = 0; id && p < aligned.size(); ++p)
            for (std::size_t k = 0; k < s.objects.size(); ++k)
                if (id->get(p) == s.objects[k].id) {
                    ++seen[k];
                    flagged[k] += result->scan_change[p] != 0;
                }
        if (dir) {
            const std::string stem = name + "_office_" + std::to_string(i);
            save_cloud(*dir / ("office_scan_" + std::to_string(i) + ".ply"), aligned);
            save_cloud(*dir / (stem + "_scan.ply"), annotate_scan(aligned, *result));
            save_cloud(*dir / (stem + "_removed.ply"), annotate_reference(s.reference, *result));
        }
    }
    std::printf(
        "\n  %s: %zu scan points new, %zu map voxels gone over the %zu scans; build %.1f ms, "
        "detect %.1f ms a scan\n",
        name.c_str(), new_points, gone, s.scans.size(), build_ms,
        detect_ms / static_cast<double>(std::max<std::size_t>(1, s.scans.size())));
    for (std::size_t k = 0; k < s.objects.size(); ++k)
        std::printf(
            "    %-20s %5zu of %5zu points flagged new\n",
            (s.objects[k].name + " (" + std::string(sim::change_kind_name(s.objects[k].kind)) + ")")
                .c_str(),
            flagged[k], seen[k]);
    print_scores("appeared", predicted, truth);
}

std::string office_summary(const sim::Simulation& s) {
    std::string objects;
    for (const sim::ObjectTruth& o : s.objects)
        objects += (objects.empty() ? "" : ", ") + o.name + " " +
                   std::string(sim::change_kind_name(o.kind));
    return "the simulated office (`mapdiff simulate --scenario office --seed " +
           std::to_string(s.seed) + "`): a " + s.reference_sensor + " map, " +
           std::to_string(s.scans.size()) + " " + s.scan_sensor + " scans at estimated poses; " +
           objects;
}

int run_demo(const DemoOptions& o) {
    // Every method is made first, so a bad name fails before anything runs or is written.
    std::vector<std::pair<std::string, std::unique_ptr<Detector>>> detectors;
    for (const std::string& name : demo_methods(o.methods)) {
        auto detector = make_detector(name, {});
        if (!detector) throw Failure(detector.error().message);
        detectors.emplace_back(name, std::move(*detector));
    }
    std::optional<StagedFolder> staged;
    if (!o.output_dir.empty()) staged.emplace(o.output_dir);
    const std::filesystem::path* dir = staged ? &staged->path() : nullptr;

    sim::DemoSceneConfig config;
    config.seed = o.seed;
    const sim::DemoScene scene = sim::make_demo_scene(config);
    std::printf("mapdiff demo: a furnished 8 x 6 m room, %zu reference points, %zu scan points\n",
                scene.reference.size(), scene.scan.size());
    std::printf("  truth: a crate removed (%s), a box added (%s)\n", "0.6 x 0.6 x 0.5 m",
                "0.4 x 0.4 x 0.4 m");
    if (dir) save_truth_clouds(scene, *dir);
    Progress progress;
    std::optional<sim::Simulation> office;
    for (const auto& [name, detector] : detectors) {
        RunContext ctx = progress.context(o.threads);
        if (!detector->builds_from_scans()) {
            run_on_room(scene, name, *detector, ctx, dir);
            continue;
        }
        if (!office) {
            auto s = sim::simulate_scenario("office", o.seed, {}, ctx);
            if (!s) throw Failure("office: " + s.error().message);
            office = std::move(*s);
            if (dir) save_cloud(*dir / "office_reference.ply", office->reference);
            std::printf("\nmapdiff demo: methods that cast each beam from its sensor run on %s\n",
                        office_summary(*office).c_str());
        }
        run_on_office(*office, name, *detector, ctx, dir);
    }
    if (staged) {
        staged->publish();
        std::printf("\n  wrote the clouds (truth in `change`) and results to %s\n",
                    o.output_dir.c_str());
    }
    return 0;
}

}  // namespace

std::function<int()> add_demo(CLI::App& app) {
    auto o = std::make_shared<DemoOptions>();
    CLI::App* cmd = app.add_subcommand("demo", "run the change detectors on a built-in scene");
    cmd->add_option("--seed", o->seed, "scene seed")->capture_default_str();
    cmd->add_option("--output", o->output_dir, "also write the scene and results to this folder");
    cmd->add_option("--method", o->methods,
                    "methods to run (comma or space separated; all: every method)")
        ->delimiter(',')
        ->capture_default_str();
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)");
    return [o] { return run_demo(*o); };
}

}  // namespace mapdiff::cli
