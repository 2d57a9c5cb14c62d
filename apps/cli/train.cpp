// mapdiff train: the occupancy pipeline's random-forest cluster classifier from simulated
// sorties ("Reliable Real-time Change Detection and Mapping for 3D LiDARs", Sections III-E, IV-B).
//
// For every seed the scenario is simulated, the occupancy detector (with its clustering, every
// cluster kept: classifier=none) runs over the sortie scan by scan against the map ray cast from
// the reference scans, and each cluster is labelled from the simulator's truth: dynamic when
// most of its members are on changed objects (scan points with truth `change`, map voxels holding
// a reference point of a removed or moved object). The forest is trained on the --seeds clusters
// and scored on the --test-seeds ones: the ROC of the forest and of the threshold rules T_min,
// T_max, T_med (paper Fig. 6), the Youden operating point (saved in the model), and, on the
// test sorties, change mapping (change_map.hpp) with each classifier: mapped-object precision
// and recall per n_overlap (paper Table I, object_match.hpp), and the per-stage times.
// With --model a saved forest is scored instead, on the test sorties only (nothing is trained),
// so a model can be measured on sorties simulated with other settings than those it was fit on.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <tuple>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/eval/bench.hpp"
#include "mapdiff/eval/curves.hpp"
#include "mapdiff/eval/object_match.hpp"
#include "mapdiff/methods/change_map.hpp"
#include "mapdiff/methods/occupancy_clusters.hpp"
#include "mapdiff/methods/occupancy_features.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/scenario.hpp"

namespace mapdiff::cli {

namespace fs = std::filesystem;

namespace {

struct TrainOptions {
    std::string scenario = "plant", seeds = "1-4", test_seeds = "5-6", output, curves, model;
    std::string n_overlap = "2,3";
    std::vector<std::string> sets, scenario_sets;
    int threads = 0;
    occupancy::ForestConfig forest;
    double object_margin_m = 0.1;
};

// "1-4", "1,3,5" or a mix ("1-3,7").
std::vector<std::uint64_t> parse_seeds(const std::string& text, const std::string& option) {
    std::vector<std::uint64_t> out;
    std::stringstream in(text);
    for (std::string part; std::getline(in, part, ',');) {
        std::uint64_t a = 0, b = 0;
        char dash = 0;
        std::stringstream p(part);
        if (!(p >> a)) throw Failure(option + ": '" + text + "' is not a seed list like 1-4");
        b = a;
        if (p >> dash && (dash != '-' || !(p >> b) || b < a))
            throw Failure(option + ": '" + text + "' is not a seed list like 1-4");
        for (std::uint64_t s = a; s <= b; ++s) out.push_back(s);
    }
    if (out.empty()) throw Failure(option + ": no seeds");
    return out;
}

std::vector<int> parse_ints(const std::string& text, const std::string& option) {
    std::vector<int> out;
    std::stringstream in(text);
    for (std::string part; std::getline(in, part, ',');) {
        try {
            out.push_back(std::stoi(part));
        } catch (const std::exception&) {
            throw Failure(option + ": '" + text + "' is not a list of integers");
        }
        if (out.back() < 1) throw Failure(option + ": values must be >= 1");
    }
    return out;
}

// One sortie's clusters, labelled, without their member lists.
struct Sortie {
    std::uint64_t seed = 0;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    std::vector<eval::ObjectBox> truth;
    std::vector<std::vector<Cluster>> clusters;     // per scan
    std::vector<std::vector<std::uint8_t>> labels;  // per scan, per cluster: 1 dynamic
    std::map<std::string, std::vector<double>> stage_ms;
};

std::vector<eval::ObjectBox> truth_boxes(const sim::Simulation& s) {
    std::vector<eval::ObjectBox> out;
    auto add = [&](const sim::Box3& b, bool appearing, int id) {
        if (b.valid())
            out.push_back(
                {Eigen::AlignedBox3d(b.min.cast<double>(), b.max.cast<double>()), appearing, id});
    };
    for (const sim::ObjectTruth& o : s.objects) {
        if (o.kind != sim::ChangeKind::Removed) add(o.current_box, true, o.id);
        if (o.kind != sim::ChangeKind::Appeared) add(o.reference_box, false, o.id);
    }
    return out;
}

double parameter(const Detector& d, const std::string& key) {
    for (const ParamInfo& p : d.parameters())
        if (p.key == key) return std::stod(p.value);
    throw Failure("train: the detector has no parameter " + key);
}

Sortie run_sortie(const TrainOptions& o,
                  std::uint64_t seed,
                  const sim::ScenarioSettings& settings,
                  const Detector& detector,
                  const RunContext& ctx,
                  Progress& progress) {
    const std::string where = o.scenario + " seed " + std::to_string(seed);
    progress.stage(where + ": simulating");
    auto simulated = sim::simulate_scenario(o.scenario, seed, settings, ctx);
    if (!simulated) throw Failure(simulated.error().message);
    const sim::Simulation& s = *simulated;
    Sortie out;
    out.seed = seed;
    out.origin = s.reference.origin;
    out.truth = truth_boxes(s);

    std::vector<PointCloud> reference_scans;
    for (std::size_t k = 0; k < s.reference_scans.size() && k < s.stations.size(); ++k) {
        PointCloud c = transform_to_origin(s.reference_scans[k], s.stations[k], s.reference.origin);
        c.sensor_pose = s.stations[k];
        reference_scans.push_back(std::move(c));
    }
    progress.stage(where + ": building the map");
    OnlineDetector online(detector);
    if (auto built = online.build(s.reference, reference_scans, ctx); !built)
        throw Failure(where + ": " + built.error().message);

    // Map voxels holding a point of a removed or moved object: the truth of the gone side.
    const auto inv = static_cast<float>(1.0 / parameter(detector, "resolution_m"));
    VoxelMap<std::int32_t> gone(1.0 / inv);  // voxel -> object id
    // Which object each such voxel belongs to, to count the scans that observed each object.
    const std::vector<std::uint8_t> ref_truth = sim::change_labels(s.reference);
    const Field* ref_ids = s.reference.field("object_id");
    for (std::size_t i = 0; i < s.reference.size() && i < ref_truth.size(); ++i)
        if (ref_truth[i] && is_finite(s.reference.points[i]))
            gone[voxel_key(s.reference.points[i], inv)] =
                ref_ids ? ref_ids->as<std::int32_t>()[i] : 0;
    std::map<std::pair<int, bool>, std::size_t> seen;  // (object id, appearing) -> scans

    for (std::size_t i = 0; i < s.scans.size(); ++i) {
        const sim::SimulatedScan& scan = s.scans[i];
        if (!check_input(scan.cloud).empty()) continue;  // a frame that saw nothing
        progress.stage(where + ": scan " + std::to_string(i + 1) + " of " +
                       std::to_string(s.scans.size()));
        // The sensor at the scan's frame origin, as `mapdiff sequence` places it: occupancy casts
        // its rays from there.
        const PointCloud aligned =
            to_reference_frame(scan.cloud, scan.estimated_pose, s.reference.origin);
        auto result = online.detect(aligned, ctx);
        if (!result)
            throw Failure(where + ": scan " + std::to_string(i) + ": " + result.error().message);
        const std::vector<std::uint8_t> scan_truth = sim::change_labels(scan.cloud);
        // An object counts as observed by a scan with 10 of its new points or 5 of its crossed
        // voxels in it.
        std::map<std::pair<int, bool>, std::size_t> hits;
        if (const Field* ids = scan.cloud.field("object_id"))
            for (std::size_t k = 0; k < scan_truth.size(); ++k)
                if (scan_truth[k]) ++hits[{ids->as<std::int32_t>()[k], true}];
        for (std::size_t v = 0; v < result->reference_observed.size(); ++v)
            if (result->reference_observed[v])
                if (const auto* id = gone.find(voxel_key(result->reference_points[v], inv)))
                    ++hits[{*id, false}];
        for (const auto& [key, n] : hits) seen[key] += n >= (key.second ? 10u : 5u);
        std::vector<std::uint8_t> labels;
        for (Cluster& c : result->clusters) {
            std::size_t on_change = 0;
            for (std::uint32_t m : c.members)
                on_change +=
                    c.appeared ? scan_truth[m] != 0
                               : gone.find(voxel_key(result->reference_points[m], inv)) != nullptr;
            labels.push_back(2 * on_change > c.members.size());
            c.members.clear();
            c.members.shrink_to_fit();
        }
        for (const StageTime& t : result->timings) out.stage_ms[t.stage].push_back(t.ms);
        out.clusters.push_back(std::move(result->clusters));
        out.labels.push_back(std::move(labels));
    }
    for (eval::ObjectBox& t : out.truth) {
        auto it = seen.find({t.id, t.appearing});
        t.seen_in = it == seen.end() ? 0 : it->second;
    }
    return out;
}

struct Samples {
    std::vector<float> x, y;
    std::vector<const Cluster*> clusters;
};

Samples samples(const std::vector<Sortie>& runs) {
    Samples s;
    for (const Sortie& r : runs)
        for (std::size_t i = 0; i < r.clusters.size(); ++i)
            for (std::size_t k = 0; k < r.clusters[i].size(); ++k) {
                const Cluster& c = r.clusters[i][k];
                s.x.insert(s.x.end(), c.features.begin(), c.features.end());
                s.y.push_back(r.labels[i][k]);
                s.clusters.push_back(&c);
            }
    return s;
}

struct Curve {
    std::string name;
    std::vector<CurvePoint> points;
    double auc = 0;
    CurvePoint youden;
};

Curve roc(const std::string& name, const std::vector<float>& scores, const std::vector<float>& y) {
    std::vector<std::uint8_t> truth(y.begin(), y.end());
    auto points = sweep(scores, truth);
    if (!points) throw Failure(points.error().message);
    Curve c{name, std::move(points).value(), 0, {}};
    c.auc = roc_auc(c.points);
    double best = -1;
    for (const CurvePoint& p : c.points)
        if (p.tpr - p.fpr > best) {
            best = p.tpr - p.fpr;
            c.youden = p;
        }
    return c;
}

// At most about 1000 points, evenly by index, always the first and the last.
void write_curve(const fs::path& file, const Curve& c) {
    std::string text = "threshold,precision,recall,fpr,tpr\n";
    char line[160];
    const std::size_t n = c.points.size(), step = std::max<std::size_t>(1, n / 1000);
    for (std::size_t i = 0; i < n; ++i) {
        if (i % step != 0 && i + 1 != n) continue;
        const CurvePoint& p = c.points[i];
        std::snprintf(line, sizeof line, "%.6g,%.6g,%.6g,%.6g,%.6g\n", double(p.threshold),
                      p.precision, p.recall, p.fpr, p.tpr);
        text += line;
    }
    save_text(file, text);
}

// A sortie's confirmed changes with one classifier and n_overlap, scored against its truth.
eval::ObjectScore map_sortie(const Sortie& r,
                             occupancy::Rule rule,
                             double classify_threshold,
                             const occupancy::Forest* forest,
                             int n_overlap,
                             double margin_m,
                             std::size_t min_seen) {
    change_map::ChangeMap map;
    change_map::Config cfg;
    cfg.n_overlap = n_overlap;
    for (const std::vector<Cluster>& scan : r.clusters) {
        std::vector<Cluster> judged = scan;
        if (auto ok = occupancy::classify(judged, rule, classify_threshold, forest); !ok)
            throw Failure(ok.error().message);
        change_map::update(map, change_map::observations_from_clusters(judged, r.origin), cfg);
    }
    std::vector<eval::ObjectBox> confirmed;
    for (const change_map::Cluster& c : map.clusters)
        if (c.status != change_map::Status::Candidate)
            confirmed.push_back({Eigen::AlignedBox3d(c.observation.box.min, c.observation.box.max),
                                 c.observation.kind == change_map::Kind::Appearing, 0});
    return eval::score_objects(eval::merge_boxes(confirmed, margin_m), r.truth, margin_m, min_seen);
}

void add(eval::ObjectScore& a, const eval::ObjectScore& b) {
    a.mapped += b.mapped;
    a.mapped_correct += b.mapped_correct;
    a.truth += b.truth;
    a.truth_found += b.truth_found;
    a.truth_appearing += b.truth_appearing;
    a.found_appearing += b.found_appearing;
    a.truth_disappearing += b.truth_disappearing;
    a.found_disappearing += b.found_disappearing;
}

void print_timings(const std::vector<Sortie>& runs) {
    std::map<std::string, std::vector<double>> all;
    std::vector<double> total;
    for (const Sortie& r : runs)
        for (const auto& [stage, ms] : r.stage_ms)
            all[stage].insert(all[stage].end(), ms.begin(), ms.end());
    std::printf("\nper-stage time, ms per scan (test sorties):\n%-16s %10s %10s\n", "stage",
                "median", "mean");
    const std::vector<std::string> order{"ground",       "raycast",    "appearing",     "veil",
                                         "disappearing", "clustering", "classification"};
    double sum_median = 0;
    for (const std::string& stage : order) {
        auto it = all.find(stage);
        if (it == all.end()) continue;
        double mean = 0;
        for (double v : it->second) mean += v;
        mean /= double(it->second.size());
        const double m = median(it->second);
        sum_median += m;
        std::printf("%-16s %10.1f %10.1f\n", stage.c_str(), m, mean);
    }
    std::printf("%-16s %10.1f\n", "sum of medians", sum_median);
}

Expected<occupancy::Forest> train_forest(const TrainOptions& o,
                                         const Samples& tr,
                                         const RunContext& ctx,
                                         Progress& progress) {
    const auto dynamic = std::size_t(std::count(tr.y.begin(), tr.y.end(), 1.0f));
    if (dynamic == 0 || dynamic == tr.y.size())
        throw Failure("train: the training clusters are all of one class; more seeds needed");
    progress.stage("training the forest");
    std::vector<std::string> names(occupancy::kFeatureNames.begin(),
                                   occupancy::kFeatureNames.end());
    occupancy::ForestConfig fc = o.forest;
    fc.threads = ctx.threads > 0 ? ctx.threads : 1;
    auto forest = occupancy::Forest::train(tr.x, occupancy::kFeatureCount, tr.y, names, fc);
    if (!forest) throw Failure(forest.error().message);
    return forest;
}

Expected<occupancy::Forest> load_forest(const std::string& path) {
    auto forest = occupancy::Forest::load(path);
    if (!forest) throw Failure(forest.error().message);
    if (forest->columns() != occupancy::kFeatureCount)
        throw Failure(path + ": the model has " + std::to_string(forest->columns()) +
                      " features, occupancy computes " + std::to_string(occupancy::kFeatureCount));
    return forest;
}

int run_train(const TrainOptions& o) {
    Progress progress;
    const std::vector<std::uint64_t> train_seeds =
        o.model.empty() ? parse_seeds(o.seeds, "--seeds") : std::vector<std::uint64_t>{};
    const std::vector<std::uint64_t> test_seeds = parse_seeds(o.test_seeds, "--test-seeds");
    for (auto s : test_seeds)
        if (std::find(train_seeds.begin(), train_seeds.end(), s) != train_seeds.end())
            throw Failure("train: seed " + std::to_string(s) + " is in --seeds and --test-seeds");
    const std::vector<int> overlaps = parse_ints(o.n_overlap, "--n-overlap");
    Settings settings = collect_settings(o.sets, "");
    settings.emplace_back("classifier", "none");  // every cluster kept and labelled
    settings.emplace_back("clusters", "true");
    auto detector = make_detector("occupancy", settings);
    if (!detector) throw Failure(detector.error().message);
    Settings judged = collect_settings(o.sets, "");  // the classify_threshold the rules use
    auto rules_detector = make_detector("occupancy", judged);
    if (!rules_detector) throw Failure(rules_detector.error().message);
    const double classify_threshold = parameter(**rules_detector, "classify_threshold");
    sim::ScenarioSettings scenario_settings;
    for (const std::string& kv : o.scenario_sets) {
        const auto eq = kv.find('=');
        if (eq == std::string::npos) throw Failure("--scenario-set: '" + kv + "' is not key=value");
        scenario_settings.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
    }
    if (!o.model.empty() && !o.output.empty())
        throw Failure("train: --model scores a saved forest; it cannot be written with --output");
    if (!o.output.empty() && fs::path(o.output).has_parent_path() &&
        !fs::is_directory(fs::path(o.output).parent_path()))
        throw Failure(o.output + ": its folder does not exist");

    // A saved forest is read first, so a bad file fails before the sorties are simulated.
    std::optional<Expected<occupancy::Forest>> loaded;
    if (!o.model.empty()) loaded = load_forest(o.model);
    const RunContext ctx = progress.context(o.threads);
    std::vector<Sortie> train, test;
    for (auto s : train_seeds)
        train.push_back(run_sortie(o, s, scenario_settings, **detector, ctx, progress));
    for (auto s : test_seeds)
        test.push_back(run_sortie(o, s, scenario_settings, **detector, ctx, progress));

    const Samples tr = samples(train), te = samples(test);
    auto count = [](const std::vector<float>& y) {
        return std::size_t(std::count(y.begin(), y.end(), 1.0f));
    };
    std::printf("clusters: train %zu (%zu dynamic), test %zu (%zu dynamic)\n", tr.y.size(),
                count(tr.y), te.y.size(), count(te.y));
    auto forest = loaded ? std::move(*loaded) : train_forest(o, tr, ctx, progress);
    const double model_threshold = forest->threshold;
    auto predicted = forest->predict(te.x, occupancy::kFeatureCount);
    if (!predicted) throw Failure(predicted.error().message);

    std::vector<Curve> curves{roc("forest", *predicted, te.y)};
    for (auto [name, rule] :
         {std::pair{"T_min", occupancy::Rule::Min}, std::pair{"T_max", occupancy::Rule::Max},
          std::pair{"T_med", occupancy::Rule::Median}}) {
        std::vector<float> stat;
        for (const Cluster* c : te.clusters) stat.push_back(occupancy::rule_statistic(*c, rule));
        curves.push_back(roc(name, stat, te.y));
    }
    forest->threshold = curves[0].youden.threshold;
    std::printf("\nROC on the test seeds (%s):\n%-8s %7s %10s %7s %7s %7s %7s\n",
                o.test_seeds.c_str(), "curve", "AUC", "youden_at", "tpr", "fpr", "prec", "rec");
    for (const Curve& c : curves)
        std::printf("%-8s %7.4f %10.4g %7.3f %7.3f %7.3f %7.3f\n", c.name.c_str(), c.auc,
                    double(c.youden.threshold), c.youden.tpr, c.youden.fpr, c.youden.precision,
                    c.youden.recall);
    std::printf("\nforest ROC (threshold fpr tpr), every %zuth point:\n",
                std::max<std::size_t>(1, curves[0].points.size() / 20));
    for (std::size_t i = 0; i < curves[0].points.size();
         i += std::max<std::size_t>(1, curves[0].points.size() / 20))
        std::printf("  %.4f %.4f %.4f\n", double(curves[0].points[i].threshold),
                    curves[0].points[i].fpr, curves[0].points[i].tpr);

    std::printf("\nchange mapping on the test sorties (objects, margin %.2f m):\n",
                o.object_margin_m);
    std::printf(
        "recall over all true changes, and over those observed (10 new points or 5 crossed "
        "voxels) in at least n_overlap + 1 scans\n");
    std::printf("%-16s %3s %6s %7s %9s %7s %10s %10s %9s %12s\n", "classifier", "n", "mapped",
                "correct", "precision", "recall", "appear", "gone", "observed", "obs. recall");
    nlohmann::json mapping = nlohmann::json::array();
    // The forest at its Youden point and at stricter operating points: with few dynamic clusters
    // among many, the Youden point lets many false ones into the map.
    const double youden = forest->threshold;
    std::vector<std::tuple<std::string, occupancy::Rule, double>> variants{
        {"T_med", occupancy::Rule::Median, 0.0},
        {"forest@youden", occupancy::Rule::Forest, youden}};
    if (!o.model.empty()) {  // also the operating point saved in the model
        char name[32];
        std::snprintf(name, sizeof name, "forest@%.3f", model_threshold);
        variants.emplace_back(name, occupancy::Rule::Forest, model_threshold);
    }
    for (double t : {0.3, 0.5, 0.7})
        if (t > youden) {
            char name[32];
            std::snprintf(name, sizeof name, "forest@%.1f", t);
            variants.emplace_back(name, occupancy::Rule::Forest, t);
        }
    for (const auto& [label, rule, operating] : variants) {
        forest->threshold = operating;
        for (int n : overlaps) {
            eval::ObjectScore all, observed;
            for (const Sortie& r : test) {
                add(all,
                    map_sortie(r, rule, classify_threshold, &*forest, n, o.object_margin_m, 0));
                add(observed, map_sortie(r, rule, classify_threshold, &*forest, n,
                                         o.object_margin_m, static_cast<std::size_t>(n) + 1));
            }
            char appear[32], gone[32];
            std::snprintf(appear, sizeof appear, "%zu/%zu", all.found_appearing,
                          all.truth_appearing);
            std::snprintf(gone, sizeof gone, "%zu/%zu", all.found_disappearing,
                          all.truth_disappearing);
            std::printf("%-16s %3d %6zu %7zu %9.3f %7.3f %10s %10s %4zu/%-4zu %12.3f\n",
                        label.c_str(), n, all.mapped, all.mapped_correct, all.precision(),
                        all.recall(), appear, gone, observed.truth_found, observed.truth,
                        observed.recall());
            mapping.push_back({{"classifier", label},
                               {"n_overlap", n},
                               {"mapped", all.mapped},
                               {"correct", all.mapped_correct},
                               {"truth", all.truth},
                               {"found", all.truth_found},
                               {"appearing", {all.found_appearing, all.truth_appearing}},
                               {"disappearing", {all.found_disappearing, all.truth_disappearing}},
                               {"observed_truth", observed.truth},
                               {"observed_found", observed.truth_found}});
        }
    }
    forest->threshold = youden;
    print_timings(test);

    if (!o.curves.empty()) {
        std::error_code ec;
        fs::create_directories(o.curves, ec);
        if (ec) throw Failure(o.curves + ": cannot create the folder: " + ec.message());
        nlohmann::json j{{"scenario", o.scenario},
                         {"seeds", o.seeds},
                         {"test_seeds", o.test_seeds},
                         {"model", o.model},
                         {"classify_threshold", classify_threshold},
                         {"mapping", mapping},
                         {"curves", nlohmann::json::array()}};
        for (const Curve& c : curves) {
            write_curve(fs::path(o.curves) / ("roc_" + c.name + ".csv"), c);
            j["curves"].push_back({{"name", c.name},
                                   {"file", "roc_" + c.name + ".csv"},
                                   {"auc", c.auc},
                                   {"youden_threshold", c.youden.threshold},
                                   {"youden_tpr", c.youden.tpr},
                                   {"youden_fpr", c.youden.fpr}});
        }
        save_text(fs::path(o.curves) / "train.json", j.dump(2) + "\n");
    }
    if (!o.output.empty()) {
        if (auto saved = forest->save(o.output); !saved) throw Failure(saved.error().message);
        std::printf("\nmodel: %s (operating threshold %.4f)\n", o.output.c_str(),
                    forest->threshold);
    }
    return 0;
}

}  // namespace

std::function<int()> add_train(CLI::App& app) {
    auto o = std::make_shared<TrainOptions>();
    CLI::App* cmd = app.add_subcommand(
        "train", "train occupancy's random-forest cluster classifier on simulated sorties");
    cmd->add_option("--scenario", o->scenario, "simulated scenario (plant, street, ...)");
    cmd->add_option("--seeds", o->seeds, "training seeds, e.g. 1-4 or 1,2,5");
    cmd->add_option("--test-seeds", o->test_seeds, "held-out seeds for the ROC and the mapping");
    cmd->add_option("--output", o->output, "model file to write (XGBoost JSON)");
    cmd->add_option("--model", o->model,
                    "score this saved forest on the test seeds instead of training one");
    cmd->add_option("--curves", o->curves, "folder for the ROC CSVs and train.json");
    cmd->add_option("--set", o->sets, "occupancy parameter key=value (repeatable)");
    cmd->add_option("--scenario-set", o->scenario_sets, "scenario parameter key=value");
    cmd->add_option("--n-overlap", o->n_overlap, "change-mapping n_overlap values, e.g. 2,3");
    cmd->add_option("--trees", o->forest.trees, "trees in the forest")->check(CLI::Range(1, 5000));
    cmd->add_option("--max-depth", o->forest.max_depth, "tree depth")->check(CLI::Range(1, 30));
    cmd->add_option("--forest-seed", o->forest.seed, "random seed of the forest");
    cmd->add_option("--object-margin", o->object_margin_m, "m: box margin for object matching");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    return [o] { return run_train(*o); };
}

}  // namespace mapdiff::cli
