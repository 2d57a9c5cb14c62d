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
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <tuple>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/eval/bench.hpp"
#include "mapdiff/eval/curves.hpp"
#include "mapdiff/eval/object_match.hpp"
#include "mapdiff/methods/change_map.hpp"
#include "mapdiff/methods/occupancy.hpp"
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
    std::string n_overlap = "2,3", cache, dump;
    double label_share = 0.5;     // dynamic when more than this share of the members is on a change
    double object_balance = 0.0;  // exponent of the per-change weighting of dynamic clusters
    bool choose_on_train = false;
    std::vector<std::string> sets, scenario_sets;
    int threads = 0;
    occupancy::ForestConfig forest;
    double object_margin_m = 0.1;
    double box_padding_m = change_map::Config{}.box_padding_m;  // change mapping's box growth
    int retire_after_scans = 0;  // change mapping's retiring window (0: off)
    // Change mapping's evidence minima (change_map.hpp; 0 off): --choose-on-train picks one with
    // the threshold; else the first, or with --model the model's when not given.
    std::string evidence;
    std::vector<double> evidences{0.0};
    // Change mapping's presence limits (change_map.hpp max_seen_in_place; 1 off), chosen like
    // the evidence minimum.
    std::string seen_in_place;
    std::vector<double> seen_limits{1.0};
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

std::vector<double> parse_numbers(const std::string& text, const std::string& option) {
    std::vector<double> out;
    std::stringstream in(text);
    for (std::string part; std::getline(in, part, ',');) {
        std::size_t used = 0;
        try {
            out.push_back(std::stod(part, &used));
        } catch (const std::exception&) {
            used = 0;
        }
        if (used == 0 || used != part.size())
            throw Failure(option + ": '" + text + "' is not a list of numbers");
    }
    if (out.empty()) throw Failure(option + ": '" + text + "' is not a list of numbers");
    return out;
}

// How many of a cluster's members lie on each true change of its kind: (object id, count).
using OnChange = std::vector<std::pair<int, std::size_t>>;

std::size_t members_on_changes(const OnChange& on) {
    std::size_t total = 0;
    for (const auto& [id, n] : on) total += n;
    return total;
}

// One sortie's clusters, labelled, without their member lists.
struct Sortie {
    std::uint64_t seed = 0;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    std::vector<eval::ObjectBox> truth;
    std::vector<std::vector<Cluster>> clusters;     // per scan
    std::vector<std::vector<std::uint8_t>> labels;  // per scan, per cluster: 1 dynamic
    std::vector<std::vector<OnChange>> on_change;   // per scan, per cluster
    std::map<std::string, std::vector<double>> stage_ms;
};

std::vector<eval::ObjectBox> truth_boxes(const sim::Simulation& s) {
    std::vector<eval::ObjectBox> out;
    auto add = [&](const sim::Box3& b, bool appearing, int id) {
        if (!b.valid()) return;
        eval::ObjectBox t;
        t.box = Eigen::AlignedBox3d(b.min.cast<double>(), b.max.cast<double>());
        t.appearing = appearing;
        t.id = id;
        out.push_back(std::move(t));
    };
    for (const sim::ObjectTruth& o : s.objects) {
        if (o.kind != sim::ChangeKind::Removed) add(o.current_box, true, o.id);
        if (o.kind != sim::ChangeKind::Appeared) add(o.reference_box, false, o.id);
    }
    return out;
}

// Labels from the members on changes: dynamic when more than `share` of them are (a fresh
// sortie and a cached one alike).
std::vector<std::vector<std::uint8_t>> labels_of(const Sortie& r, double share) {
    std::vector<std::vector<std::uint8_t>> out(r.clusters.size());
    for (std::size_t i = 0; i < r.clusters.size(); ++i)
        for (std::size_t k = 0; k < r.clusters[i].size(); ++k)
            out[i].push_back(double(members_on_changes(r.on_change[i][k])) >
                             share * double(r.clusters[i][k].num_points));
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

    progress.stage(where + ": building the map");
    OnlineDetector online(detector);
    online.track_presence(true);  // the cache keeps seen_in_place for any --seen-in-place
    if (auto built = online.build(s.reference, sim::station_scans(s), ctx); !built)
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
        std::vector<OnChange> on;
        const Field* ids = scan.cloud.field("object_id");
        for (Cluster& c : result->clusters) {
            std::map<int, std::size_t> per_object;
            for (std::uint32_t m : c.members) {
                if (c.appeared) {
                    if (scan_truth[m]) ++per_object[ids ? ids->as<std::int32_t>()[m] : 0];
                } else if (const auto* id =
                               gone.find(voxel_key(result->reference_points[m], inv))) {
                    ++per_object[*id];
                }
            }
            on.emplace_back(per_object.begin(), per_object.end());
            c.members.clear();
            c.members.shrink_to_fit();
        }
        out.on_change.push_back(std::move(on));
        for (const StageTime& t : result->timings) out.stage_ms[t.stage].push_back(t.ms);
        out.clusters.push_back(std::move(result->clusters));
    }
    out.labels = labels_of(out, o.label_share);
    for (eval::ObjectBox& t : out.truth) {
        auto it = seen.find({t.id, t.appearing});
        t.seen_in = it == seen.end() ? 0 : it->second;
    }
    return out;
}

// --cache: a sortie's clusters (features, boxes, members on changes), truth and stage times in
// a binary file, reused when the scenario, seed and every setting are the same (the key is
// stored and compared). Labels are derived on load, so --label-share needs no new simulation.
class Binary {
  public:
    // `size`: the bytes a file being read holds, which bounds every count read from it.
    explicit Binary(std::fstream& f, std::uint64_t size = 0) : f_(f), left_(size) {}
    template <class T>
    void put(const T& v) {
        f_.write(reinterpret_cast<const char*>(&v), sizeof v);
    }
    template <class T>
    T get() {
        T v{};
        f_.read(reinterpret_cast<char*>(&v), sizeof v);
        if (!f_ || left_ < sizeof v)
            throw Failure("--cache: a cached sortie file is truncated; delete it");
        left_ -= sizeof v;
        return v;
    }
    // A count of what follows, each at least a byte: more than the file has left is corruption,
    // not a reason to allocate it.
    std::uint64_t count() {
        const auto n = get<std::uint64_t>();
        if (n > left_) throw Failure("--cache: a cached sortie file is corrupt; delete it");
        return n;
    }
    void put_string(const std::string& t) {
        put<std::uint64_t>(t.size());
        f_.write(t.data(), static_cast<std::streamsize>(t.size()));
    }
    std::string get_string() {
        std::string t(count(), '\0');
        f_.read(t.data(), static_cast<std::streamsize>(t.size()));
        if (!f_) throw Failure("--cache: a cached sortie file is truncated; delete it");
        left_ -= t.size();
        return t;
    }

  private:
    std::fstream& f_;
    std::uint64_t left_;
};

// 2: scans cast from their own sensor (main 9d9c4e2); 3: clusters keep seen_in_place; 4: seen
// in place means hit; 5: hits inside occupied voxels score 0 (zero_inside_voxels); 6: the voxel
// walk's crossings from a closed form (ties may go the other way)
constexpr std::uint32_t kCacheVersion = 6;

std::string cache_key(const TrainOptions& o, std::uint64_t seed) {
    std::string key = "mapdiff train cache v" + std::to_string(kCacheVersion) + "\n" + o.scenario +
                      "\nseed " + std::to_string(seed);
    for (const std::string& kv : o.scenario_sets) key += "\nscenario " + kv;
    // The rules' classify_threshold is applied to cached clusters, not used to make them.
    for (const std::string& kv : o.sets)
        if (kv.rfind("classify_threshold=", 0) != 0) key += "\nset " + kv;
    return key;
}

fs::path cache_file(const TrainOptions& o, std::uint64_t seed) {
    std::uint64_t h = 1469598103934665603ull;  // FNV-1a: stable across builds
    for (unsigned char ch : cache_key(o, seed)) h = (h ^ ch) * 1099511628211ull;
    char name[96];
    std::snprintf(name, sizeof name, "%s-seed%llu-%016llx.bin", o.scenario.c_str(),
                  static_cast<unsigned long long>(seed), static_cast<unsigned long long>(h));
    return fs::path(o.cache) / name;
}

void save_sortie(const TrainOptions& o, const Sortie& r) {
    const fs::path file = cache_file(o, r.seed);
    fs::path tmp = file;
    tmp += ".tmp";
    {
        std::fstream f(tmp, std::ios::out | std::ios::binary | std::ios::trunc);
        if (!f) throw Failure(tmp.string() + ": cannot write the cached sortie");
        Binary b(f);
        b.put_string(cache_key(o, r.seed));
        for (int k = 0; k < 3; ++k) b.put(r.origin[k]);
        b.put<std::uint64_t>(r.truth.size());
        for (const eval::ObjectBox& t : r.truth) {
            for (int k = 0; k < 3; ++k) b.put(t.box.min()[k]), b.put(t.box.max()[k]);
            b.put<std::uint8_t>(t.appearing);
            b.put<std::int32_t>(t.id);
            b.put<std::uint64_t>(t.seen_in);
        }
        b.put<std::uint64_t>(r.clusters.size());
        for (std::size_t i = 0; i < r.clusters.size(); ++i) {
            b.put<std::uint64_t>(r.clusters[i].size());
            for (std::size_t k = 0; k < r.clusters[i].size(); ++k) {
                const Cluster& c = r.clusters[i][k];
                b.put(c.id);
                b.put<std::uint8_t>(c.appeared);
                for (int d = 0; d < 3; ++d) b.put(c.box_min[d]), b.put(c.box_max[d]);
                b.put(c.num_points);
                b.put(c.seen_in_place);
                b.put<std::uint64_t>(c.features.size());
                for (float v : c.features) b.put(v);
                b.put<std::uint64_t>(r.on_change[i][k].size());
                for (const auto& [id, n] : r.on_change[i][k])
                    b.put<std::int32_t>(id), b.put<std::uint64_t>(n);
            }
        }
        b.put<std::uint64_t>(r.stage_ms.size());
        for (const auto& [stage, ms] : r.stage_ms) {
            b.put_string(stage);
            b.put<std::uint64_t>(ms.size());
            for (double v : ms) b.put(v);
        }
        if (!f) throw Failure(tmp.string() + ": cannot write the cached sortie");
    }
    std::error_code ec;
    fs::rename(tmp, file, ec);
    if (ec) throw Failure(file.string() + ": " + ec.message());
}

std::optional<Sortie> load_sortie(const TrainOptions& o, std::uint64_t seed) {
    const fs::path file = cache_file(o, seed);
    std::fstream f(file, std::ios::in | std::ios::binary);
    if (!f) return std::nullopt;
    std::error_code ec;
    const std::uintmax_t size = fs::file_size(file, ec);
    if (ec) return std::nullopt;
    Binary b(f, size);
    if (b.get_string() != cache_key(o, seed)) return std::nullopt;  // a hash collision
    Sortie r;
    r.seed = seed;
    for (int k = 0; k < 3; ++k) r.origin[k] = b.get<double>();
    r.truth.resize(b.count());
    for (eval::ObjectBox& t : r.truth) {
        Eigen::Vector3d lo, hi;
        for (int k = 0; k < 3; ++k) lo[k] = b.get<double>(), hi[k] = b.get<double>();
        t.box = Eigen::AlignedBox3d(lo, hi);
        t.appearing = b.get<std::uint8_t>() != 0;
        t.id = b.get<std::int32_t>();
        t.seen_in = b.get<std::uint64_t>();
    }
    r.clusters.resize(b.count());
    r.on_change.resize(r.clusters.size());
    for (std::size_t i = 0; i < r.clusters.size(); ++i) {
        r.clusters[i].resize(b.count());
        for (Cluster& c : r.clusters[i]) {
            c.id = b.get<std::uint32_t>();
            c.appeared = b.get<std::uint8_t>() != 0;
            for (int d = 0; d < 3; ++d)
                c.box_min[d] = b.get<float>(), c.box_max[d] = b.get<float>();
            c.num_points = b.get<std::uint32_t>();
            c.seen_in_place = b.get<float>();
            c.features.resize(b.count());
            for (float& v : c.features) v = b.get<float>();
            OnChange on(b.count());
            for (auto& [id, n] : on) id = b.get<std::int32_t>(), n = b.get<std::uint64_t>();
            r.on_change[i].push_back(std::move(on));
        }
    }
    for (std::uint64_t n = b.count(); n > 0; --n) {
        const std::string stage = b.get_string();
        std::vector<double>& ms = r.stage_ms[stage];
        ms.resize(b.count());
        for (double& v : ms) v = b.get<double>();
    }
    r.labels = labels_of(r, o.label_share);
    return r;
}

// A sortie from the cache when there, else simulated and detected (and cached).
Sortie sortie(const TrainOptions& o,
              std::uint64_t seed,
              const sim::ScenarioSettings& settings,
              const Detector& detector,
              const RunContext& ctx,
              Progress& progress) {
    if (!o.cache.empty())
        if (auto cached = load_sortie(o, seed)) {
            std::printf("%s seed %llu: clusters from %s\n", o.scenario.c_str(),
                        static_cast<unsigned long long>(seed), cache_file(o, seed).c_str());
            return std::move(*cached);
        }
    Sortie r = run_sortie(o, seed, settings, detector, ctx, progress);
    if (!o.cache.empty()) save_sortie(o, r);
    return r;
}

struct Samples {
    std::vector<float> x, y, w;  // w: per-row training weight (all 1 unless --object-balance)
    std::vector<const Cluster*> clusters;
};

// The true change holding most of a cluster's members, or -1.
int top_change(const OnChange& on) {
    std::size_t best = 0;
    int id = -1;
    for (const auto& [object, n] : on)
        if (n > best) best = n, id = object;
    return id;
}

// --object-balance: a dynamic cluster weighs (m / n)^balance, n the dynamic clusters of its true
// change (the one holding most of its members) and m the mean of n over all changes, so a small
// object seen in 5 clusters is not outvoted by a large one seen in 200 (balance 1: every change
// weighs the same in all and the dynamic clusters together weigh what they did; 0: every
// cluster weighs 1). Static clusters weigh 1.
std::vector<float> object_weights(const std::vector<Sortie>& runs, double balance) {
    using Key = std::tuple<std::uint64_t, bool, int>;  // seed, appearing, change id
    std::map<Key, std::size_t> per_change;
    std::size_t dynamic = 0;
    auto key = [](const Sortie& r, std::size_t i, std::size_t k) {
        return Key{r.seed, r.clusters[i][k].appeared, top_change(r.on_change[i][k])};
    };
    for (const Sortie& r : runs)
        for (std::size_t i = 0; i < r.clusters.size(); ++i)
            for (std::size_t k = 0; k < r.clusters[i].size(); ++k)
                if (r.labels[i][k]) ++per_change[key(r, i, k)], ++dynamic;
    const double mean = per_change.empty() ? 1.0 : double(dynamic) / double(per_change.size());
    std::vector<float> w;
    for (const Sortie& r : runs)
        for (std::size_t i = 0; i < r.clusters.size(); ++i)
            for (std::size_t k = 0; k < r.clusters[i].size(); ++k)
                w.push_back(r.labels[i][k] ? static_cast<float>(std::pow(
                                                 mean / double(per_change[key(r, i, k)]), balance))
                                           : 1.0f);
    return w;
}

Samples samples(const std::vector<Sortie>& runs, double object_balance = 0.0) {
    Samples s;
    for (const Sortie& r : runs)
        for (std::size_t i = 0; i < r.clusters.size(); ++i)
            for (std::size_t k = 0; k < r.clusters[i].size(); ++k) {
                const Cluster& c = r.clusters[i][k];
                s.x.insert(s.x.end(), c.features.begin(), c.features.end());
                s.y.push_back(r.labels[i][k]);
                s.clusters.push_back(&c);
            }
    if (object_balance > 0) s.w = object_weights(runs, object_balance);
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

// Change mapping's settings from the options, at one n_overlap and evidence minimum.
change_map::Config mapping_config(const TrainOptions& o,
                                  int n_overlap,
                                  double evidence_min,
                                  double max_seen_in_place = 1.0) {
    change_map::Config cfg;
    cfg.n_overlap = n_overlap;
    cfg.box_padding_m = o.box_padding_m;
    cfg.evidence_min = evidence_min;
    cfg.max_seen_in_place = max_seen_in_place;
    cfg.retire_after_scans = o.retire_after_scans;
    return cfg;
}

// A sortie's confirmed changes with one classifier and n_overlap: the mapped objects, and (when
// `confirmed_out` is given) per scan and cluster whether change mapping confirmed it.
std::vector<eval::ObjectBox> map_sortie(
    const Sortie& r,
    occupancy::Rule rule,
    double classify_threshold,
    const occupancy::Forest* forest,
    const change_map::Config& cfg,
    double margin_m,
    std::vector<std::vector<std::uint8_t>>* confirmed_out = nullptr) {
    change_map::ChangeMap map;
    std::vector<std::pair<std::size_t, std::size_t>> where;  // map cluster -> (scan, cluster)
    for (std::size_t i = 0; i < r.clusters.size(); ++i) {
        std::vector<Cluster> judged = r.clusters[i];
        if (auto ok = occupancy::classify(judged, rule, classify_threshold, forest); !ok)
            throw Failure(ok.error().message);
        std::vector<std::size_t> taken;
        const auto obs = change_map::observations_from_clusters(judged, r.origin, &taken);
        const std::size_t before = map.clusters.size();
        change_map::update(map, obs, cfg);
        for (std::size_t j = before; j < map.clusters.size(); ++j)
            where.emplace_back(i, taken[map.clusters[j].index_in_scan]);
    }
    if (confirmed_out) {
        confirmed_out->assign(r.clusters.size(), {});
        for (std::size_t i = 0; i < r.clusters.size(); ++i)
            (*confirmed_out)[i].assign(r.clusters[i].size(), 0);
    }
    std::vector<eval::ObjectBox> confirmed;
    for (std::size_t j = 0; j < map.clusters.size(); ++j) {
        const change_map::Cluster& c = map.clusters[j];
        if (c.status == change_map::Status::Candidate) continue;
        const auto [scan, k] = where[j];
        if (confirmed_out) (*confirmed_out)[scan][k] = 1;
        eval::ObjectBox b;
        b.box = Eigen::AlignedBox3d(c.observation.box.min, c.observation.box.max);
        b.appearing = c.observation.kind == change_map::Kind::Appearing;
        b.members = r.clusters[scan][k].num_points;
        b.on_change = r.on_change[scan][k];
        confirmed.push_back(std::move(b));
    }
    return eval::merge_boxes(confirmed, margin_m);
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

// --dump: clusters.csv (every cluster of every sortie) and truth.csv (the true changes).
void dump_clusters(const fs::path& dir,
                   const std::vector<std::pair<std::string, const Sortie*>>& runs,
                   occupancy::Forest& forest,
                   double classify_threshold,
                   const std::vector<double>& operating,
                   const change_map::Config& mapping,
                   double margin_m) {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw Failure(dir.string() + ": cannot create the folder: " + ec.message());
    std::string csv =
        "set,seed,scan,cluster,appeared,members,label,on_change,top_object,top_members,"
        "score,box_min_x,box_min_y,box_min_z,box_max_x,box_max_y,box_max_z";
    char cell[512];
    for (double t : operating) {
        std::snprintf(cell, sizeof cell, ",confirmed_%.3f", t);
        csv += cell;
    }
    for (auto n : occupancy::kFeatureNames) csv += "," + std::string(n);
    csv += "\n";
    std::string truth = "set,seed,object,appearing,seen_in,min_x,min_y,min_z,max_x,max_y,max_z\n";
    const double saved = forest.threshold;
    for (const auto& [set, r] : runs) {
        std::vector<std::vector<std::vector<std::uint8_t>>> confirmed(operating.size());
        for (std::size_t t = 0; t < operating.size(); ++t) {
            forest.threshold = operating[t];
            map_sortie(*r, occupancy::Rule::Forest, classify_threshold, &forest, mapping, margin_m,
                       &confirmed[t]);
        }
        for (std::size_t i = 0; i < r->clusters.size(); ++i) {
            std::vector<float> x;
            for (const Cluster& c : r->clusters[i])
                x.insert(x.end(), c.features.begin(), c.features.end());
            auto score = forest.predict(x, occupancy::kFeatureCount);
            if (!score) throw Failure(score.error().message);
            for (std::size_t k = 0; k < r->clusters[i].size(); ++k) {
                const Cluster& c = r->clusters[i][k];
                const std::size_t on = members_on_changes(r->on_change[i][k]);
                const int top = top_change(r->on_change[i][k]);
                std::size_t top_n = 0;
                for (const auto& [id, n] : r->on_change[i][k])
                    if (id == top) top_n = n;
                std::snprintf(cell, sizeof cell, "%s,%llu,%zu,%zu,%d,%u,%d,%zu,%d,%zu,%.5f",
                              set.c_str(), static_cast<unsigned long long>(r->seed), i, k,
                              int(c.appeared), c.num_points, int(r->labels[i][k]), on, top, top_n,
                              double((*score)[k]));
                csv += cell;
                const Eigen::Vector3d lo = r->origin + c.box_min.cast<double>();
                const Eigen::Vector3d hi = r->origin + c.box_max.cast<double>();
                for (double v : {lo.x(), lo.y(), lo.z(), hi.x(), hi.y(), hi.z()}) {
                    std::snprintf(cell, sizeof cell, ",%.3f", v);
                    csv += cell;
                }
                for (std::size_t t = 0; t < operating.size(); ++t)
                    csv += confirmed[t][i][k] ? ",1" : ",0";
                for (float v : c.features) {
                    std::snprintf(cell, sizeof cell, ",%.6g", double(v));
                    csv += cell;
                }
                csv += "\n";
            }
        }
        for (const eval::ObjectBox& t : r->truth) {
            std::snprintf(cell, sizeof cell, "%s,%llu,%d,%d,%zu", set.c_str(),
                          static_cast<unsigned long long>(r->seed), t.id, int(t.appearing),
                          t.seen_in);
            truth += cell;
            for (double v : {t.box.min().x(), t.box.min().y(), t.box.min().z(), t.box.max().x(),
                             t.box.max().y(), t.box.max().z()}) {
                std::snprintf(cell, sizeof cell, ",%.3f", v);
                truth += cell;
            }
            truth += "\n";
        }
    }
    forest.threshold = saved;
    save_text(dir / "clusters.csv", csv);
    save_text(dir / "truth.csv", truth);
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
    auto forest = occupancy::Forest::train(tr.x, occupancy::kFeatureCount, tr.y, names, fc, tr.w);
    if (!forest) throw Failure(forest.error().message);
    return forest;
}

// --choose-on-train: the forest's operating point from the training sorties alone. Each training
// sortie is scored by a forest fit on the other training sorties (its own clusters would score
// too well), mapped at n_overlap, and the threshold of a grid with the highest mapped-object F1
// (precision and recall summed over the sorties) is taken; ties go to the higher threshold.
// With several --evidence (or --seen-in-place) values, the threshold with the evidence minimum
// and presence limit; ties go to the earlier values.
struct OperatingPoint {
    double threshold = 0.5, evidence_min = 0.0, max_seen_in_place = 1.0;
};

OperatingPoint choose_operating_point(const TrainOptions& o,
                                      const std::vector<Sortie>& train,
                                      int n_overlap,
                                      double classify_threshold,
                                      const RunContext& ctx,
                                      Progress& progress) {
    if (train.size() < 2) throw Failure("--choose-on-train: needs at least two training seeds");
    std::vector<occupancy::Forest> folds;
    for (std::size_t k = 0; k < train.size(); ++k) {
        std::vector<Sortie> others;
        for (std::size_t j = 0; j < train.size(); ++j)
            if (j != k) others.push_back(train[j]);
        progress.stage("operating point: forest without seed " + std::to_string(train[k].seed));
        auto fold = train_forest(o, samples(others, o.object_balance), ctx, progress);
        folds.push_back(std::move(fold).value());
    }
    std::printf(
        "\noperating point on the training seeds (each scored by a forest fit on the "
        "others), n_overlap %d:\n%9s %8s %8s %6s %7s %9s %7s %7s\n",
        n_overlap, "threshold", "evidence", "in_place", "mapped", "correct", "precision", "recall",
        "F1");
    OperatingPoint best;
    double best_f1 = -1;
    for (double s : o.seen_limits)
        for (double e : o.evidences) {
            double best_here = -1;  // ties at one evidence value go to the higher threshold
            OperatingPoint here;
            for (int step = 1; step < 20; ++step) {
                const double t = 0.05 * step;
                eval::ObjectScore sum;
                for (std::size_t k = 0; k < train.size(); ++k) {
                    folds[k].threshold = t;
                    add(sum, eval::score_objects(
                                 map_sortie(train[k], occupancy::Rule::Forest, classify_threshold,
                                            &folds[k], mapping_config(o, n_overlap, e, s),
                                            o.object_margin_m),
                                 train[k].truth));
                }
                const double p = sum.mapped ? sum.precision() : 0.0;
                const double r = sum.truth ? sum.recall() : 0.0;
                const double f1 = p + r > 0 ? 2 * p * r / (p + r) : 0.0;
                std::printf("%9.2f %8.3g %8.3g %6zu %7zu %9.3f %7.3f %7.3f\n", t, e, s, sum.mapped,
                            sum.mapped_correct, p, r, f1);
                if (f1 >= best_here) best_here = f1, here = {t, e, s};
            }
            if (best_here > best_f1) best_f1 = best_here, best = here;
        }
    std::printf("chosen: %.2f, evidence %.3g, in place %.3g (F1 %.3f)\n", best.threshold,
                best.evidence_min, best.max_seen_in_place, best_f1);
    return best;
}

Expected<occupancy::Forest> load_forest(const std::string& path) {
    auto forest = occupancy::Forest::load(path);
    if (!forest) throw Failure(forest.error().message);
    if (forest->columns() != occupancy::kFeatureCount)
        throw Failure(path + ": the model has " + std::to_string(forest->columns()) +
                      " features, occupancy computes " + std::to_string(occupancy::kFeatureCount));
    return forest;
}

int run_train(TrainOptions o) {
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
    if (!(o.label_share >= 0 && o.label_share < 1))
        throw Failure("--label-share: must be in [0, 1)");
    if (!o.evidence.empty()) o.evidences = parse_numbers(o.evidence, "--evidence");
    if (!o.seen_in_place.empty()) o.seen_limits = parse_numbers(o.seen_in_place, "--seen-in-place");
    for (double e : o.evidences)
        for (double s : o.seen_limits)
            if (auto bad = change_map::validate(mapping_config(o, 2, e, s)); !bad.empty())
                throw Failure("--evidence / --seen-in-place / --box-padding: " + bad);
    if (o.evidences.size() > 1 && !(o.choose_on_train && o.model.empty()))
        throw Failure("--evidence: several values need --choose-on-train (and no --model)");
    if (o.seen_limits.size() > 1 && !(o.choose_on_train && o.model.empty()))
        throw Failure("--seen-in-place: several values need --choose-on-train (and no --model)");
    if (!(o.object_balance >= 0 && o.object_balance <= 1))
        throw Failure("--object-balance: must be in [0, 1]");
    if (!(o.forest.pos_weight > 0) || !std::isfinite(o.forest.pos_weight))
        throw Failure("--pos-weight: must be a positive number");
    if (!o.cache.empty()) {
        std::error_code ec;
        fs::create_directories(o.cache, ec);
        if (ec) throw Failure(o.cache + ": cannot create the cache folder: " + ec.message());
    }
    if (!o.output.empty() && fs::path(o.output).has_parent_path() &&
        !fs::is_directory(fs::path(o.output).parent_path()))
        throw Failure(o.output + ": its folder does not exist");

    // A saved forest is read first, so a bad file fails before the sorties are simulated.
    std::optional<Expected<occupancy::Forest>> loaded;
    const std::string features = occupancy::feature_settings((*detector)->parameters());
    if (!o.model.empty()) {
        loaded = load_forest(o.model);
        const std::string differ = occupancy::forest_settings_differ(**loaded, o.model, features);
        if (!differ.empty()) throw Failure(differ);
    }
    const RunContext ctx = progress.context(o.threads);
    std::vector<Sortie> train, test;
    for (auto s : train_seeds)
        train.push_back(sortie(o, s, scenario_settings, **detector, ctx, progress));
    for (auto s : test_seeds)
        test.push_back(sortie(o, s, scenario_settings, **detector, ctx, progress));

    const Samples tr = samples(train, o.object_balance), te = samples(test);
    auto count = [](const std::vector<float>& y) {
        return std::size_t(std::count(y.begin(), y.end(), 1.0f));
    };
    std::printf("clusters: train %zu (%zu dynamic), test %zu (%zu dynamic)\n", tr.y.size(),
                count(tr.y), te.y.size(), count(te.y));
    auto forest = loaded ? std::move(*loaded) : train_forest(o, tr, ctx, progress);
    if (!loaded) forest->trained_with = features;
    const double model_threshold = forest->threshold;
    std::optional<double> chosen;
    // The evidence minimum of the mapping below: chosen with the threshold, else the given one,
    // else (--model) the model's.
    double evidence = o.evidence.empty() && loaded ? forest->evidence_min : o.evidences.front();
    double in_place =
        o.seen_in_place.empty() && loaded ? forest->max_seen_in_place : o.seen_limits.front();
    if (o.choose_on_train && o.model.empty()) {
        const OperatingPoint p =
            choose_operating_point(o, train, overlaps.front(), classify_threshold, ctx, progress);
        chosen = p.threshold;
        evidence = p.evidence_min;
        in_place = p.max_seen_in_place;
    }
    if (!loaded) forest->evidence_min = evidence, forest->max_seen_in_place = in_place;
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

    std::printf(
        "\nchange mapping on the test sorties (objects, margin %.2f m, evidence %.3g, in place "
        "%.3g):\n",
        o.object_margin_m, evidence, in_place);
    std::printf(
        "recall over all true changes, and over those observed (10 new points or 5 crossed "
        "voxels) in at least n_overlap + 1 scans\n");
    std::printf(
        "a mapped object is correct when more than half its members are on true changes, and "
        "finds the one holding most; box P/R: the earlier rule (box touches a change)\n");
    std::printf("%-16s %3s %6s %7s %9s %7s %10s %10s %9s %12s %7s %7s\n", "classifier", "n",
                "mapped", "correct", "precision", "recall", "appear", "gone", "observed",
                "obs. recall", "box P", "box R");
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
    if (chosen) {
        char name[32];
        std::snprintf(name, sizeof name, "forest@train%.2f", *chosen);
        variants.emplace_back(name, occupancy::Rule::Forest, *chosen);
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
            eval::ObjectScore all, observed, box;
            for (const Sortie& r : test) {
                const auto mapped =
                    map_sortie(r, rule, classify_threshold, &*forest,
                               mapping_config(o, n, evidence, in_place), o.object_margin_m);
                add(all, eval::score_objects(mapped, r.truth));
                add(observed,
                    eval::score_objects(mapped, r.truth, static_cast<std::size_t>(n) + 1));
                add(box, eval::score_objects_by_box(mapped, r.truth, o.object_margin_m));
            }
            char appear[32], gone[32];
            std::snprintf(appear, sizeof appear, "%zu/%zu", all.found_appearing,
                          all.truth_appearing);
            std::snprintf(gone, sizeof gone, "%zu/%zu", all.found_disappearing,
                          all.truth_disappearing);
            std::printf("%-16s %3d %6zu %7zu %9.3f %7.3f %10s %10s %4zu/%-4zu %12.3f %7.3f %7.3f\n",
                        label.c_str(), n, all.mapped, all.mapped_correct, all.precision(),
                        all.recall(), appear, gone, observed.truth_found, observed.truth,
                        observed.recall(), box.precision(), box.recall());
            mapping.push_back({{"classifier", label},
                               {"n_overlap", n},
                               {"mapped", all.mapped},
                               {"correct", all.mapped_correct},
                               {"truth", all.truth},
                               {"found", all.truth_found},
                               {"appearing", {all.found_appearing, all.truth_appearing}},
                               {"disappearing", {all.found_disappearing, all.truth_disappearing}},
                               {"observed_truth", observed.truth},
                               {"observed_found", observed.truth_found},
                               {"box_correct", box.mapped_correct},
                               {"box_found", box.truth_found}});
        }
    }
    // The saved operating point: the training seeds' choice when made, else the Youden point of
    // the test sorties' ROC.
    forest->threshold = chosen ? *chosen : youden;
    print_timings(test);
    if (!o.dump.empty()) {
        std::vector<std::pair<std::string, const Sortie*>> runs;
        for (const Sortie& r : train) runs.emplace_back("train", &r);
        for (const Sortie& r : test) runs.emplace_back("test", &r);
        std::vector<double> operating{youden, 0.5};
        if (chosen) operating.insert(operating.begin() + 1, *chosen);
        if (!o.model.empty()) operating.insert(operating.begin() + 1, model_threshold);
        dump_clusters(o.dump, runs, *forest, classify_threshold, operating,
                      mapping_config(o, 2, evidence, in_place), o.object_margin_m);
    }

    if (!o.curves.empty()) {
        std::error_code ec;
        fs::create_directories(o.curves, ec);
        if (ec) throw Failure(o.curves + ": cannot create the folder: " + ec.message());
        nlohmann::json j{{"scenario", o.scenario},
                         {"seeds", o.seeds},
                         {"test_seeds", o.test_seeds},
                         {"model", o.model},
                         {"classify_threshold", classify_threshold},
                         {"object_balance", o.object_balance},
                         {"evidence_min", evidence},
                         {"max_seen_in_place", in_place},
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
    cmd->add_option("--object-margin", o->object_margin_m,
                    "m: boxes closer than twice this are one mapped object");
    cmd->add_option("--box-padding", o->box_padding_m,
                    "change mapping: metres each cluster box grows on every side (default 0.0375)")
        ->check(CLI::Range(0.0, 10.0));
    cmd->add_option("--retire-after", o->retire_after_scans,
                    "change mapping: retire a candidate no cluster overlapped for this many scans "
                    "(default 0: never)")
        ->check(CLI::Range(0, 1000000));
    cmd->add_option("--pos-weight", o->forest.pos_weight,
                    "weight of a dynamic cluster against a static one in training");
    cmd->add_option("--evidence", o->evidence,
                    "change mapping: a cluster is confirmed only when its score plus the best "
                    "supporting score of each supporting scan reaches this (default 0: off; "
                    "with --model, the model's); a list, e.g. 0,1.5,2, with --choose-on-train");
    cmd->add_option("--seen-in-place", o->seen_in_place,
                    "change mapping: a disappearing cluster more than this share of whose "
                    "members earlier scans saw in place is not mapped (default 1: off; with "
                    "--model, the model's); a list, e.g. 1,0.5, with --choose-on-train");
    cmd->add_option("--object-balance", o->object_balance,
                    "weigh each dynamic cluster by (mean clusters per change / its change's)^B, "
                    "0 to 1 (default 0: unweighted)");
    cmd->add_option("--label-share", o->label_share,
                    "a cluster is dynamic when more than this share of its members is on a "
                    "change (default 0.5)");
    cmd->add_flag("--choose-on-train", o->choose_on_train,
                  "choose the saved operating point on the training seeds (mapped-object F1 at "
                  "the first --n-overlap, each seed scored by a forest fit on the others)");
    cmd->add_option("--cache", o->cache,
                    "folder: keep each sortie's clusters there and reuse them when the scenario, "
                    "seed and settings are the same");
    cmd->add_option("--dump", o->dump,
                    "folder: every cluster of every sortie (features, label, members on changes, "
                    "forest score, confirmed or not) and the true changes, as CSV");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    return [o] { return run_train(*o); };
}

}  // namespace mapdiff::cli
