// mapdiff bench: chosen methods over chosen simulated scenarios and seeds, scored against the
// scenes' exact truth (the scoring itself is mapdiff/eval/bench.hpp). For each scenario and seed
// the scene is simulated in memory, each method's model is built once on the reference, and every
// scan is judged in its estimated pose, online (as `mapdiff sequence` runs it). Writes
// results.json, results.csv, results.md, curves/*.csv and, when matplotlib is there, PR and ROC
// plots; prints the markdown tables.

#include "mapdiff/eval/bench.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "align_options.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/align/sequence_aligner.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/scenario.hpp"
#include "report.hpp"
#include "staging.hpp"

#ifndef MAPDIFF_PLOT_SCRIPT
#define MAPDIFF_PLOT_SCRIPT ""
#endif

namespace mapdiff::cli {

namespace fs = std::filesystem;

namespace {

struct BenchOptions {
    std::vector<std::string> methods, scenarios, sets, scenario_sets;
    std::vector<std::uint64_t> seeds{1};
    std::string output;
    int threads = 0;
    double voxel_size_m = 0.4;
    double object_margin_m = 0.05;
    std::size_t curve_points = 1000;
    bool plots = true;
    std::string align = "none";  // icp, ndt: align every scan from its estimated pose first
    std::vector<std::string> align_sets;
    bool align_chain = false;  // start each alignment from the previous scan's correction
};

// One column of the tables: a registry method with its settings. `label` is the spec as given
// (`ndt-class` or `ndt-class:overlap=false:voting=false`), so variants of one method can be
// compared side by side.
struct MethodRun {
    std::string label, method;
    Settings settings;
    std::unique_ptr<Detector> detector;
};

struct ScenarioRun {
    std::string name;
    sim::ScenarioSettings settings;
};

std::vector<std::string> split(const std::string& text, char sep) {
    std::vector<std::string> out;
    std::size_t at = 0;
    while (true) {
        const std::size_t end = text.find(sep, at);
        out.push_back(text.substr(at, end == std::string::npos ? std::string::npos : end - at));
        if (end == std::string::npos) return out;
        at = end + 1;
    }
}

// "key=value" -> (key, value); `what` names the flag in the error.
std::pair<std::string, std::string> key_value(const std::string& text, const std::string& what) {
    const auto eq = text.find('=');
    if (eq == std::string::npos || eq == 0) {
        std::string msg(what);
        msg.append(" '").append(text).append("': expected key=value");
        throw Failure(msg);
    }
    return {text.substr(0, eq), text.substr(eq + 1)};
}

// "NAME.key=value" with the dot before the '=' -> (NAME, "key=value"); no such dot: ("", text).
std::pair<std::string, std::string> scoped(const std::string& text) {
    const auto eq = text.find('=');
    const auto dot = text.find('.');
    if (dot == std::string::npos || (eq != std::string::npos && dot > eq)) return {"", text};
    return {text.substr(0, dot), text.substr(dot + 1)};
}

std::vector<MethodRun> parse_methods(const BenchOptions& o) {
    if (o.methods.empty()) throw Failure("bench: --methods names no method");
    std::vector<MethodRun> runs;
    for (const std::string& spec : o.methods) {
        if (spec.empty()) throw Failure("bench: --methods has an empty entry");
        std::vector<std::string> parts = split(spec, ':');
        MethodRun run;
        run.label = spec;
        run.method = parts[0];
        if (!find_method(run.method)) {
            auto unknown = make_detector(run.method, {});  // the registry's message
            throw Failure(unknown.error().message);
        }
        for (const MethodRun& r : runs)
            if (r.label == spec) throw Failure("bench: method '" + spec + "' is listed twice");
        runs.push_back(std::move(run));
    }
    // --set METHOD.key=value: for every entry of that method, before the entry's own settings.
    for (const std::string& s : o.sets) {
        auto [name, rest] = scoped(s);
        if (name.empty()) throw Failure("--set '" + s + "': expected METHOD.key=value");
        bool used = false;
        for (MethodRun& r : runs)
            if (r.method == name) {
                r.settings.push_back(key_value(rest, "--set"));
                used = true;
            }
        if (!used) throw Failure("--set '" + s + "': no method " + name + " among --methods");
    }
    for (MethodRun& r : runs) {
        std::vector<std::string> parts = split(r.label, ':');
        for (std::size_t k = 1; k < parts.size(); ++k)
            r.settings.push_back(key_value(parts[k], "--methods entry '" + r.label + "':"));
        auto detector = make_detector(r.method, r.settings);
        if (!detector) throw Failure(detector.error().message);
        r.detector = std::move(detector).value();
    }
    return runs;
}

const sim::ScenarioInfo* find_scenario(const std::string& name) {
    for (const auto& info : sim::scenarios())
        if (info.name == name) return &info;
    return nullptr;
}

std::vector<ScenarioRun> parse_scenarios(const BenchOptions& o) {
    if (o.scenarios.empty()) throw Failure("bench: --scenarios names no scenario");
    std::vector<ScenarioRun> runs;
    for (const std::string& name : o.scenarios) {
        if (!find_scenario(name)) {
            std::string known;
            for (const auto& info : sim::scenarios())
                known.append(known.empty() ? "" : ", ").append(info.name);
            throw Failure("unknown scenario '" + name + "' (known: " + known + ")");
        }
        for (const ScenarioRun& r : runs)
            if (r.name == name) throw Failure("bench: scenario '" + name + "' is listed twice");
        runs.push_back({name, {}});
    }
    // --scenario-set key=value (every scenario) or SCENARIO.key=value (that one).
    for (const std::string& s : o.scenario_sets) {
        auto [name, rest] = scoped(s);
        const auto kv = key_value(rest, "--scenario-set");
        bool used = false;
        for (ScenarioRun& r : runs) {
            if (!name.empty() && r.name != name) continue;
            const sim::ScenarioInfo& info = *find_scenario(r.name);
            const bool known = std::any_of(info.defaults.begin(), info.defaults.end(),
                                           [&](const auto& d) { return d.first == kv.first; });
            if (!known) {
                std::string keys;
                for (const auto& d : info.defaults)
                    keys.append(keys.empty() ? "" : ", ").append(d.first);
                throw Failure("--scenario-set '" + s + "': unknown parameter '" + kv.first +
                              "' for scenario " + r.name + " (known: " + keys + ")");
            }
            r.settings.push_back(kv);
            used = true;
        }
        if (!used)
            throw Failure("--scenario-set '" + s + "': no scenario " + name + " among --scenarios");
    }
    return runs;
}

// For methods that cast rays from every reference scan's own sensor (Detector::
// builds_from_scans), the scans the merged reference was made of, in its frame and origin, each
// with its station pose; empty for the others.
std::vector<PointCloud> reference_scans(const Detector& detector, const sim::Simulation& s) {
    if (!detector.builds_from_scans()) return {};
    return sim::station_scans(s);
}

std::vector<BenchObject> bench_objects(const sim::Simulation& s) {
    auto box = [](const sim::Box3& b) {
        Eigen::AlignedBox3d out;  // empty
        if (b.valid()) out = Eigen::AlignedBox3d(b.min.cast<double>(), b.max.cast<double>());
        return out;
    };
    std::vector<BenchObject> out;
    for (const sim::ObjectTruth& o : s.objects) {
        BenchObject b;
        b.id = o.id;
        b.name = o.name;
        b.size_m = o.size_m.maxCoeff();
        b.current_box = box(o.current_box);
        b.reference_box = box(o.reference_box);
        out.push_back(std::move(b));
    }
    return out;
}

// Resident memory now, and its peak since the last reset (Linux: VmHWM, reset by writing 5 to
// /proc/self/clear_refs; elsewhere, or where that is refused, the process's peak so far).
double rss_now_mb() {
    std::ifstream statm("/proc/self/statm");
    long pages_total = 0, pages_resident = 0;
    if (!(statm >> pages_total >> pages_resident)) return kUndefined;
    return static_cast<double>(pages_resident) * static_cast<double>(::sysconf(_SC_PAGESIZE)) /
           (1024.0 * 1024.0);
}
double rss_peak_mb() {
    struct rusage usage {};
    ::getrusage(RUSAGE_SELF, &usage);
    return static_cast<double>(usage.ru_maxrss) / 1024.0;  // kB on Linux
}
bool reset_rss_peak() {
    std::ofstream f("/proc/self/clear_refs");
    f << "5";
    f.flush();
    return static_cast<bool>(f);
}

// A method's run over one scenario: the score and the figures the score layer does not keep.
struct Cell {
    BenchScore score;
    double peak_rss_mb = 0;      // process peak while the method ran (scene held included)
    double method_peak_mb = 0;   // that peak above the resident memory before its build
    bool peak_was_reset = true;  // false: peaks are the process's since it started
    std::size_t skipped_scans = 0;
    std::vector<std::uint64_t> seeds;
    nlohmann::json parameters;
};

std::string file_safe(const std::string& label) {
    std::string out;
    for (char c : label) {
        const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_';
        out.push_back(ok ? c : '_');
    }
    return out;
}

std::string curve_file(const std::string& scenario, const std::string& label) {
    std::string name("curves/");
    name.append(scenario).append("__").append(file_safe(label)).append(".csv");
    return name;
}

std::string fmt(double v, const char* format) {
    if (!std::isfinite(v)) return "–";
    char buf[64];
    std::snprintf(buf, sizeof buf, format, v);
    return buf;
}
std::string pct(double v) {
    return fmt(100.0 * v, "%.1f");
}

nlohmann::json metrics_json(const Confusion& c) {
    const Metrics m = metrics(c);
    nlohmann::json j;
    for (const auto& [name, value] : metrics_table(m)) {
        if (name == "tp" || name == "fp" || name == "fn" || name == "tn")
            j[name] = static_cast<std::uint64_t>(value);
        else if (name == "precision" || name == "recall" || name == "f1" || name == "kappa" ||
                 name == "iou")
            j[name] = value;  // NaN is written as null
    }
    return j;
}

std::string curve_csv(const std::vector<CurvePoint>& curve) {
    std::string out("threshold,precision,recall,fpr,tpr\n");
    char line[160];
    for (const CurvePoint& c : curve) {
        std::snprintf(line, sizeof line, "%.9g,%.9g,%.9g,%.9g,%.9g\n", c.threshold, c.precision,
                      c.recall, c.fpr, c.tpr);
        out.append(line);
    }
    return out;
}

// Evenly by index, first and last kept (as eval's sweep decimates).
std::vector<CurvePoint> decimated(const std::vector<CurvePoint>& curve, std::size_t max_points) {
    if (max_points == 0 || curve.size() <= max_points) return curve;
    std::vector<CurvePoint> out;
    const double step = static_cast<double>(curve.size() - 1) /
                        static_cast<double>(std::max<std::size_t>(max_points - 1, 1));
    for (std::size_t k = 0; k < max_points; ++k)
        out.push_back(curve[static_cast<std::size_t>(std::llround(step * static_cast<double>(k)))]);
    return out;
}

struct Row {
    std::string scenario, label, method;
    const Cell* cell;
    BenchSummary summary;
};

nlohmann::json row_json(const Row& r) {
    const BenchSummary& s = r.summary;
    nlohmann::json j;
    j["scenario"] = r.scenario;
    j["label"] = r.label;
    j["method"] = r.method;
    j["parameters"] = r.cell->parameters;
    j["seeds"] = r.cell->seeds;
    j["sequences"] = s.sequences;
    j["scans"] = s.scans;
    j["skipped_scans"] = r.cell->skipped_scans;
    j["scan_points"] = s.scan_points;
    j["new_points"] = metrics_json(s.new_points);
    j["gone_points"] = s.has_reference_side ? metrics_json(s.gone_points) : nlohmann::json();
    j["new_voxels"] = metrics_json(s.new_voxels);
    j["gone_voxels"] = s.has_reference_side ? metrics_json(s.gone_voxels) : nlohmann::json();
    const double seqs = static_cast<double>(std::max<std::size_t>(s.sequences, 1));
    j["changed_voxels_per_sequence"] =
        static_cast<double>(s.new_voxels.tp + s.new_voxels.fp) / seqs;
    j["true_changed_voxels_per_sequence"] = static_cast<double>(s.new_voxels.tp) / seqs;
    nlohmann::json objects = nlohmann::json::array();
    for (const ObjectGroupScore& g : s.objects)
        objects.push_back({{"name", g.name},
                           {"size_m", g.size_m},
                           {"objects", g.objects},
                           {"found", g.found},
                           {"rate", g.rate}});
    j["objects"] = objects;
    j["objects_total"] = s.objects_total;
    j["objects_found"] = s.objects_found;
    j["detection_rate"] = s.objects_total ? static_cast<double>(s.objects_found) /
                                                static_cast<double>(s.objects_total)
                                          : kUndefined;
    j["time"] = {{"scan_ms_median", s.scan_time.median_ms},
                 {"scan_ms_mean", s.scan_time.mean_ms},
                 {"scan_ms_max", s.scan_time.max_ms},
                 {"build_ms_mean", s.build_time.mean_ms},
                 {"points_per_s", s.points_per_s}};
    j["memory"] = {{"peak_rss_mb", r.cell->peak_rss_mb},
                   {"method_peak_mb", r.cell->method_peak_mb},
                   {"peak_reset_per_method", r.cell->peak_was_reset}};
    j["average_precision"] = s.average_precision;
    j["roc_auc"] = s.roc_auc;
    j["curve_file"] = curve_file(r.scenario, r.label);
    nlohmann::json per = nlohmann::json::array();
    for (std::size_t k = 0; k < s.per_sequence.size(); ++k) {
        const SequenceScore& q = s.per_sequence[k];
        nlohmann::json e{{"seed", k < r.cell->seeds.size() ? r.cell->seeds[k] : 0},
                         {"new_points", metrics_json(q.scan_points)},
                         {"new_voxels", metrics_json(q.voxels_new)},
                         {"objects", q.objects},
                         {"found", q.found},
                         {"build_ms", q.build_ms}};
        if (s.has_reference_side) e["gone_points"] = metrics_json(q.reference_points);
        per.push_back(std::move(e));
    }
    j["per_seed"] = per;
    return j;
}

std::string csv_text(const std::vector<Row>& rows) {
    std::string out(
        "scenario,method,sequences,scans,scan_points,new_precision,new_recall,new_f1,new_kappa,"
        "gone_precision,gone_recall,gone_f1,gone_kappa,voxel_precision,voxel_recall,voxel_f1,"
        "changed_voxels_per_sequence,objects_found,objects_total,detection_rate,"
        "scan_ms_median,scan_ms_mean,points_per_s,build_ms_mean,peak_rss_mb,method_peak_mb,"
        "average_precision,roc_auc,detection_by_object\n");
    auto num = [](double v) {
        if (!std::isfinite(v)) return std::string();
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.6g", v);
        return std::string(buf);
    };
    for (const Row& r : rows) {
        const BenchSummary& s = r.summary;
        const Metrics n = metrics(s.new_points), v = metrics(s.new_voxels);
        const Metrics g = s.has_reference_side ? metrics(s.gone_points) : Metrics{};
        std::string label = r.label;
        if (label.find_first_of(",\"") != std::string::npos) label = "\"" + label + "\"";
        std::string by;
        for (const ObjectGroupScore& o : s.objects) {
            by.append(by.empty() ? "" : ";").append(o.name).append(":");
            by.append(std::to_string(o.found)).append("/").append(std::to_string(o.objects));
        }
        const double seqs = static_cast<double>(std::max<std::size_t>(s.sequences, 1));
        std::vector<std::string> cols{
            r.scenario,
            label,
            std::to_string(s.sequences),
            std::to_string(s.scans),
            std::to_string(s.scan_points),
            num(n.precision),
            num(n.recall),
            num(n.f1),
            num(n.kappa),
            num(g.precision),
            num(g.recall),
            num(g.f1),
            num(g.kappa),
            num(v.precision),
            num(v.recall),
            num(v.f1),
            num(static_cast<double>(s.new_voxels.tp + s.new_voxels.fp) / seqs),
            std::to_string(s.objects_found),
            std::to_string(s.objects_total),
            num(s.objects_total
                    ? static_cast<double>(s.objects_found) / static_cast<double>(s.objects_total)
                    : kUndefined),
            num(s.scan_time.median_ms),
            num(s.scan_time.mean_ms),
            num(s.points_per_s),
            num(s.build_time.mean_ms),
            num(r.cell->peak_rss_mb),
            num(r.cell->method_peak_mb),
            num(s.average_precision),
            num(s.roc_auc),
            by};
        for (std::size_t k = 0; k < cols.size(); ++k) out.append(k ? "," : "").append(cols[k]);
        out.append("\n");
    }
    return out;
}

std::string seeds_text(const std::vector<std::uint64_t>& seeds) {
    std::string out;
    for (auto s : seeds) out.append(out.empty() ? "" : ",").append(std::to_string(s));
    return out;
}

std::string markdown(const std::vector<Row>& rows, const BenchOptions& o) {
    std::string md;
    char buf[512];
    std::vector<std::string> scenarios;
    for (const Row& r : rows)
        if (std::find(scenarios.begin(), scenarios.end(), r.scenario) == scenarios.end())
            scenarios.push_back(r.scenario);
    for (const std::string& sc : scenarios) {
        std::vector<const Row*> these;
        for (const Row& r : rows)
            if (r.scenario == sc) these.push_back(&r);
        std::snprintf(buf, sizeof buf, "### %s (simulated; seeds %s; %zu scans per method)\n\n",
                      sc.c_str(), seeds_text(these.front()->cell->seeds).c_str(),
                      these.front()->summary.scans);
        md.append(buf);
        std::snprintf(buf, sizeof buf,
                      "| method | new P %% | new R %% | new F1 | new kappa | gone P %% | gone R %% "
                      "| voxel P %% | voxel R %% | changed voxels | found | ms/scan median | "
                      "ms/scan mean | Mpts/s | build ms | peak MB | AP | AUC |\n");
        md.append(buf);
        md.append("|---|");
        for (int k = 0; k < 17; ++k) md.append("---:|");
        md.append("\n");
        for (const Row* r : these) {
            const BenchSummary& s = r->summary;
            const Metrics n = metrics(s.new_points), v = metrics(s.new_voxels);
            const Metrics g = s.has_reference_side ? metrics(s.gone_points) : Metrics{};
            const double seqs = static_cast<double>(std::max<std::size_t>(s.sequences, 1));
            std::snprintf(
                buf, sizeof buf,
                "| `%s` | %s | %s | %s | %s | %s | %s | %s | %s | %s | %zu/%zu | %s | %s | %s | "
                "%s | %s | %s | %s |\n",
                r->label.c_str(), pct(n.precision).c_str(), pct(n.recall).c_str(),
                fmt(n.f1, "%.3f").c_str(), fmt(n.kappa, "%.3f").c_str(), pct(g.precision).c_str(),
                pct(g.recall).c_str(), pct(v.precision).c_str(), pct(v.recall).c_str(),
                fmt(static_cast<double>(s.new_voxels.tp + s.new_voxels.fp) / seqs, "%.0f").c_str(),
                s.objects_found, s.objects_total, fmt(s.scan_time.median_ms, "%.1f").c_str(),
                fmt(s.scan_time.mean_ms, "%.1f").c_str(), fmt(s.points_per_s / 1e6, "%.2f").c_str(),
                fmt(s.build_time.mean_ms, "%.0f").c_str(),
                fmt(r->cell->peak_rss_mb, "%.0f").c_str(), fmt(s.average_precision, "%.3f").c_str(),
                fmt(s.roc_auc, "%.3f").c_str());
            md.append(buf);
        }
        // Detection rate per object group, one column per group (ascending size).
        std::vector<std::pair<std::string, double>> groups;
        for (const Row* r : these)
            for (const ObjectGroupScore& g : r->summary.objects)
                if (std::none_of(groups.begin(), groups.end(),
                                 [&](const auto& x) { return x.first == g.name; }))
                    groups.emplace_back(g.name, g.size_m);
        std::stable_sort(groups.begin(), groups.end(),
                         [](const auto& a, const auto& b) { return a.second < b.second; });
        if (!groups.empty()) {
            md.append("\nDetection rate per object, % (found / placed):\n\n| method |");
            for (const auto& g : groups) md.append(" ").append(g.first).append(" |");
            md.append("\n|---|");
            for (std::size_t k = 0; k < groups.size(); ++k) md.append("---:|");
            md.append("\n");
            for (const Row* r : these) {
                md.append("| `").append(r->label).append("` |");
                for (const auto& g : groups) {
                    auto it = std::find_if(r->summary.objects.begin(), r->summary.objects.end(),
                                           [&](const auto& x) { return x.name == g.first; });
                    if (it == r->summary.objects.end()) {
                        md.append(" – |");
                        continue;
                    }
                    std::snprintf(buf, sizeof buf, " %s (%zu/%zu) |", pct(it->rate).c_str(),
                                  it->found, it->objects);
                    md.append(buf);
                }
                md.append("\n");
            }
        }
        md.append("\n");
    }
    const std::string threads =
        o.threads == 0 ? std::string("all cores")
                       : std::to_string(o.threads).append(o.threads == 1 ? " thread" : " threads");
    md.append(
        "Per point: new = scan points on objects that appeared (every scan), gone = reference "
        "points on removed objects (reported gone by any scan of the sequence; – where the "
        "method has no per-point reference side or nothing was removed). Per voxel: ");
    md.append(fmt(o.voxel_size_m, "%.2f"))
        .append(
            " m world grid; a voxel is changed when a changed point of any scan lies in it, "
            "flagged when a flagged one does. Changed voxels: flagged voxels per sequence. "
            "Found: a flagged point lies within ")
        .append(fmt(o.object_margin_m, "%.2f"))
        .append(" m of the object's box (at its true position). Times: each detect call, on ")
        .append(threads)
        .append(
            "; peak MB: resident memory while the method ran, the simulated scene included. "
            "AP, AUC: exact sweep over the scan points' scores.\n");
    return md;
}

std::string shell_quote(const std::string& s) {
    std::string out("'");
    for (char c : s) {
        if (c == '\'')
            out.append("'\\''");
        else
            out.push_back(c);
    }
    out.push_back('\'');
    return out;
}

// Runs scripts/plot_curves.py on the staged results; any failure is reported and skipped.
void plot(const fs::path& staged) {
    const char* env_script = std::getenv("MAPDIFF_PLOT_SCRIPT");
    const std::string script = env_script && *env_script ? env_script : MAPDIFF_PLOT_SCRIPT;
    const char* env_python = std::getenv("MAPDIFF_PYTHON");
    const std::string python = env_python && *env_python ? env_python : "/usr/bin/python3";
    std::error_code ec;
    if (script.empty() || !fs::exists(script, ec)) {
        std::fprintf(stderr, "mapdiff: plots skipped: plot script not found (%s)\n",
                     script.empty() ? "MAPDIFF_PLOT_SCRIPT unset" : script.c_str());
        return;
    }
    if (!fs::exists(python, ec)) {
        std::fprintf(stderr, "mapdiff: plots skipped: %s not found\n", python.c_str());
        return;
    }
    const fs::path log = staged / ".plot-log";
    std::string cmd = shell_quote(python);
    cmd.append(" ").append(shell_quote(script)).append(" ").append(shell_quote(staged.string()));
    cmd.append(" >/dev/null 2>").append(shell_quote(log.string()));
    const int status = std::system(cmd.c_str());
    std::string reason;
    {
        std::ifstream in(log);
        std::getline(in, reason);
    }
    fs::remove(log, ec);
    if (status != 0) {
        if (reason.empty()) reason = "the plot script failed";
        std::fprintf(stderr, "mapdiff: plots skipped: %s\n", reason.c_str());
    }
}

// What --align did to one sequence's poses.
struct AlignmentTally {
    align::AlignmentCounts counts;
    std::vector<double> error_before_m, error_after_m;
    nlohmann::json json() const {
        const auto median = [](std::vector<double> v) {
            if (v.empty()) return 0.0;
            std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2),
                             v.end());
            return v[v.size() / 2];
        };
        return {{"converged", counts.converged},
                {"degenerate_remapped", counts.degenerate_used},
                {"not_converged_kept_estimate", counts.fell_back},
                {"median_error_before_m", median(error_before_m)},
                {"median_error_after_m", median(error_after_m)}};
    }
};

// The pose each scan is detected with: its estimated pose, or with --align that pose refined
// against the reference (prepared once per sequence), as `sequence --align --allow-degenerate`
// does: a converged alignment is used, a degenerate one remapped (the determined directions
// aligned, the rest from the estimate) too, anything else keeps the (chained) estimate.
std::vector<Eigen::Isometry3d> detection_poses(const sim::Simulation& s,
                                               const BenchOptions& o,
                                               const align::AlignConfig& cfg,
                                               const RunContext& ctx,
                                               Progress& progress,
                                               const std::string& where,
                                               AlignmentTally& tally) {
    std::vector<Eigen::Isometry3d> poses;
    for (const auto& scan : s.scans) poses.push_back(scan.estimated_pose);
    if (o.align == "none") return poses;
    const auto method = align::parse_method(o.align);
    if (!method) throw Failure("--align: " + method.error().message);
    progress.stage(where + ": preparing the reference for --align " + o.align);
    auto prepared = align::prepare_reference(s.reference, *method, cfg, ctx);
    if (!prepared) throw Failure(where + ": --align: " + prepared.error().message);
    align::SequenceAligner aligner(std::move(*prepared),
                                   {.allow_degenerate = true, .chain = o.align_chain});
    for (std::size_t i = 0; i < s.scans.size(); ++i) {
        const sim::SimulatedScan& scan = s.scans[i];
        if (!check_input(scan.cloud).empty()) continue;
        if (i % 10 == 0)
            progress.stage(where + ": aligning scan " + std::to_string(i + 1) + " of " +
                           std::to_string(s.scans.size()));
        auto a = aligner.next(scan.cloud, scan.estimated_pose, ctx);
        if (!a)
            throw Failure(where + ": --align scan " + std::to_string(i) + ": " + a.error().message);
        poses[i] = a->pose;
        tally.error_before_m.push_back(
            (scan.true_pose.translation() - scan.estimated_pose.translation()).norm());
        tally.error_after_m.push_back(
            (scan.true_pose.translation() - poses[i].translation()).norm());
    }
    tally.counts = aligner.counts();
    return poses;
}

int run_bench(const BenchOptions& o) {
    if (o.output.empty()) throw Failure("bench: --output is required");
    if (!(o.voxel_size_m > 0.0)) throw Failure("bench: --voxel-size must be positive");
    if (!(o.object_margin_m >= 0.0)) throw Failure("bench: --object-margin must be >= 0");
    if (o.seeds.empty()) throw Failure("bench: --seeds names no seed");
    std::vector<MethodRun> methods = parse_methods(o);
    const std::vector<ScenarioRun> scenarios = parse_scenarios(o);
    const align::AlignConfig align_cfg = align_config(collect_settings(o.align_sets, ""));

    Progress progress;
    const RunContext ctx = progress.context(o.threads);
    BenchConfig config;
    config.voxel_size_m = o.voxel_size_m;
    config.object_margin_m = o.object_margin_m;

    // Every figure is computed before anything is written.
    std::map<std::pair<std::string, std::string>, std::unique_ptr<Cell>> cells;
    std::map<std::pair<std::string, std::string>, std::string> curves;  // file -> CSV text
    std::vector<Row> rows;
    nlohmann::json scenario_json = nlohmann::json::array();
    nlohmann::json alignments = nlohmann::json::array();
    for (const ScenarioRun& sc : scenarios) {
        for (const MethodRun& m : methods) {
            auto cell = std::make_unique<Cell>();
            cell->score = BenchScore(config);
            cell->parameters = parameters_json(m.detector->parameters());
            cells[{sc.name, m.label}] = std::move(cell);
        }
        nlohmann::json used = nlohmann::json::object();
        for (std::uint64_t seed : o.seeds) {
            const std::string where = sc.name + " seed " + std::to_string(seed);
            progress.stage(where + ": simulating");
            auto simulation = sim::simulate_scenario(sc.name, seed, sc.settings, ctx);
            if (!simulation) throw Failure(simulation.error().message);
            const sim::Simulation& s = *simulation;
            if (used.empty())
                for (const auto& [k, v] : s.parameters) used[k] = v;
            if (std::string p = check_input(s.reference); !p.empty())
                throw Failure(where + ": reference: " + p);
            const std::vector<std::uint8_t> reference_truth = sim::change_labels(s.reference);
            const std::vector<BenchObject> objects = bench_objects(s);
            AlignmentTally tally;
            const std::vector<Eigen::Isometry3d> poses =
                detection_poses(s, o, align_cfg, ctx, progress, where, tally);
            if (o.align != "none") {
                const nlohmann::json t = tally.json();
                std::fprintf(stderr,
                             "mapdiff: %s: --align %s: %d converged, %d degenerate (remapped), %d "
                             "kept the estimate; median position error %.3f m -> %.3f m\n",
                             where.c_str(), o.align.c_str(), tally.counts.converged,
                             tally.counts.degenerate_used, tally.counts.fell_back,
                             t["median_error_before_m"].get<double>(),
                             t["median_error_after_m"].get<double>());
                alignments.push_back({{"scenario", sc.name}, {"seed", seed}, {"tally", t}});
            }
            for (const MethodRun& m : methods) {
                Cell& cell = *cells[{sc.name, m.label}];
                cell.seeds.push_back(seed);
                progress.stage(where + ": building " + m.label);
                cell.peak_was_reset = reset_rss_peak() && cell.peak_was_reset;
                const double rss_before = rss_now_mb();
                OnlineDetector online(*m.detector);
                Stopwatch build_clock;
                if (auto built = online.build(s.reference, reference_scans(*m.detector, s), ctx);
                    !built)
                    throw Failure(where + ": " + m.label + ": reference: " + built.error().message);
                const double build_ms = build_clock.ms();
                if (auto begun =
                        cell.score.begin_sequence(s.reference, reference_truth, objects, build_ms);
                    !begun)
                    throw Failure(begun.error().message);
                for (std::size_t i = 0; i < s.scans.size(); ++i) {
                    const sim::SimulatedScan& scan = s.scans[i];
                    if (!check_input(scan.cloud).empty()) {  // e.g. a frame that saw nothing
                        ++cell.skipped_scans;
                        continue;
                    }
                    if (i % 50 == 49)
                        progress.stage(where + ": " + m.label + " scan " + std::to_string(i + 1) +
                                       " of " + std::to_string(s.scans.size()));
                    // The sensor at the scan's frame origin, as `mapdiff sequence` places it.
                    const PointCloud aligned =
                        to_reference_frame(scan.cloud, poses[i], s.reference.origin);
                    Stopwatch clock;
                    auto result = online.detect(aligned, ctx);
                    const double ms = clock.ms();
                    if (!result)
                        throw Failure(where + ": " + m.label + ": scan " + std::to_string(i) +
                                      ": " + result.error().message);
                    if (std::string p = check_result(*result, s.reference.size(), aligned.size());
                        !p.empty())
                        throw Failure(m.label + " broke its contract: " + p);
                    const Eigen::Isometry3d correction = scan.true_pose * poses[i].inverse();
                    if (auto added = cell.score.add_scan(aligned, sim::change_labels(scan.cloud),
                                                         correction, *result, ms);
                        !added)
                        throw Failure(where + ": " + m.label + ": " + added.error().message);
                }
                cell.score.end_sequence();
                const double peak = rss_peak_mb();
                cell.peak_rss_mb = std::max(cell.peak_rss_mb, peak);
                cell.method_peak_mb = std::max(cell.method_peak_mb, peak - rss_before);
            }
        }
        scenario_json.push_back({{"name", sc.name}, {"seeds", o.seeds}, {"parameters", used}});
        for (const MethodRun& m : methods) {
            const Cell& cell = *cells[{sc.name, m.label}];
            rows.push_back({sc.name, m.label, m.method, &cell, cell.score.summary()});
            curves[{sc.name, m.label}] =
                curve_csv(decimated(cell.score.scores().curve(), o.curve_points));
        }
    }

    nlohmann::json results;
    results["simulated"] = true;
    results["note"] =
        "figures from simulated scenes (mapdiff simulate), scored against their exact truth";
    results["settings"] = {{"voxel_size_m", o.voxel_size_m},
                           {"object_margin_m", o.object_margin_m},
                           {"threads", o.threads},
                           {"curve_points", o.curve_points}};
    results["scenarios"] = scenario_json;
    if (o.align != "none")
        results["alignment"] = {
            {"method", o.align}, {"chain", o.align_chain}, {"sequences", alignments}};
    results["results"] = nlohmann::json::array();
    for (const Row& r : rows) results["results"].push_back(row_json(r));
    const std::string md = markdown(rows, o);

    StagedFolder staged(o.output);
    save_text(staged.path() / "results.json", results.dump(2) + "\n");
    save_text(staged.path() / "results.csv", csv_text(rows));
    save_text(staged.path() / "results.md", md);
    std::error_code ec;
    fs::create_directories(staged.path() / "curves", ec);
    if (ec) throw Failure(o.output + ": cannot create curves/: " + ec.message());
    for (const auto& [key, text] : curves)
        save_text(staged.path() / curve_file(key.first, key.second), text);
    if (o.plots) plot(staged.path());
    staged.publish();
    std::fputs(md.c_str(), stdout);
    return 0;
}

}  // namespace

std::function<int()> add_bench(CLI::App& app) {
    auto o = std::make_shared<BenchOptions>();
    CLI::App* cmd = app.add_subcommand(
        "bench", "score methods on simulated scenarios against exact truth (tables, curves)");
    cmd->add_option("--methods", o->methods,
                    "comma-separated methods; an entry may carry settings, "
                    "e.g. ndt-class:overlap=false:voting=false (its label in the tables)")
        ->required()
        ->delimiter(',');
    cmd->add_option("--scenarios", o->scenarios,
                    "comma-separated scenarios (see `mapdiff simulate --list`)")
        ->required()
        ->delimiter(',');
    cmd->add_option("--seeds", o->seeds, "comma-separated seeds, one sequence each")
        ->delimiter(',')
        ->capture_default_str();
    cmd->add_option("--set", o->sets,
                    "METHOD.key=value: a parameter for every entry of that method (repeatable)");
    cmd->add_option("--scenario-set", o->scenario_sets,
                    "key=value for every scenario, or SCENARIO.key=value (repeatable), "
                    "e.g. frames=10");
    cmd->add_option("--output", o->output, "folder: results.json, results.csv, results.md, curves/")
        ->required();
    cmd->add_option("--voxel-size", o->voxel_size_m,
                    "m: voxel of the per-voxel scores and the changed-voxel count")
        ->capture_default_str();
    cmd->add_option("--object-margin", o->object_margin_m,
                    "m: an object is found when a flagged point lies within this of its box")
        ->capture_default_str();
    cmd->add_option("--curve-points", o->curve_points,
                    "most points per curve CSV (0: all; AP and AUC always use all)")
        ->capture_default_str();
    cmd->add_option("--align", o->align,
                    "align every scan from its estimated pose first: icp, ndt, pf, none (a "
                    "degenerate alignment is used remapped, a failed one keeps the estimate)")
        ->check(CLI::IsMember({"icp", "ndt", "pf", "none"}))
        ->capture_default_str();
    cmd->add_option("--align-set", o->align_sets, "alignment parameter key=value (repeatable)");
    cmd->add_flag("--align-chain", o->align_chain,
                  "start each scan's alignment from its estimate corrected by the previous scan's "
                  "alignment (as sequence --align-chain)");
    cmd->add_option("--threads", o->threads, "worker threads (0 = all cores)")
        ->check(CLI::Range(0, 1024));
    cmd->add_flag(
        "--no-plots", [o](std::int64_t) { o->plots = false; },
        "skip the PNG plots (they need /usr/bin/python3 with matplotlib)");
    return [o] { return run_bench(*o); };
}

}  // namespace mapdiff::cli
