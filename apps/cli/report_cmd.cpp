// mapdiff report and mapdiff render: looking at detect results (a page with a 3D viewer, or a
// PNG). RESULT is the JSON of `mapdiff detect --report`, which names every file of the run.

#include <algorithm>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/view/overview.hpp"
#include "report_page.hpp"
#include "result_files.hpp"

namespace mapdiff::cli {

namespace {

struct ReportOptions {
    std::vector<std::string> results;
    std::string output;
    std::string truth, reference_truth;
    bool no_truth = false;
    std::size_t max_points = PageConfig{}.max_points;
    int width = 800, height = 600;
};

TruthOptions truth_options(const ReportOptions& o) {
    return {!o.no_truth, o.truth, o.reference_truth};
}

LoadedResult load(const std::string& path, const TruthOptions& truth) {
    try {
        return load_result(path, truth);
    } catch (const nlohmann::json::exception& e) {
        throw Failure(path + ": unexpected content (" + e.what() + ")");
    }
}

int run_report(const ReportOptions& o) {
    if (o.results.size() > 1 && (!o.truth.empty() || !o.reference_truth.empty()))
        throw Failure("report: --truth and --reference-truth go with a single RESULT");
    std::vector<LoadedResult> loaded;
    for (const auto& path : o.results) loaded.push_back(load(path, truth_options(o)));
    PageConfig cfg;
    cfg.max_points = o.max_points;
    save_text(o.output, report_html(loaded, cfg));
    return 0;
}

// Points of `side` whose change flag is `changed`.
std::vector<Eigen::Vector3f> pick(const ResultSide& side, bool changed) {
    std::vector<Eigen::Vector3f> out;
    for (std::size_t i = 0; i < side.points.size(); ++i)
        if (side.finite[i] && (side.change[i] != 0) == changed) out.push_back(side.points[i]);
    return out;
}

int run_render(const ReportOptions& o) {
    const LoadedResult r = load(o.results.front(), TruthOptions{false, "", ""});
    // The reference is the grey context (the output's unchanged points when there is none, as
    // with --model). Changed points are drawn bigger and over the context, whatever is in front
    // (a ceiling in a top-down view of a room), keeping their own depth order (bias 10 km).
    std::vector<Eigen::Vector3f> context = pick(r.reference, false);
    if (context.empty()) context = pick(r.output, false);
    const std::vector<Eigen::Vector3f> gone = pick(r.reference, true), added = pick(r.output, true);
    const view::SplatStyle grey{1, 0.0f}, changed{2, 1e4f};
    const view::OverviewLayer layers[] = {{context, {200, 200, 200}, true, grey},
                                          {gone, {224, 65, 58}, false, changed},
                                          {added, {57, 196, 90}, false, changed}};
    view::OverviewConfig cfg;
    cfg.panel_width_px = o.width;
    cfg.panel_height_px = o.height;
    auto png = view::encode_png(view::render_overview(layers, cfg));
    if (!png) throw Failure(o.output + ": " + png.error().message);
    save_text(o.output, std::string(png->begin(), png->end()));
    return 0;
}

}  // namespace

std::function<int()> add_report(CLI::App& app) {
    auto o = std::make_shared<ReportOptions>();
    CLI::App* cmd = app.add_subcommand(
        "report", "one self-contained HTML page with a 3D viewer, metrics and PR / ROC plots");
    cmd->add_option("result", o->results,
                    "JSON of `mapdiff detect --report` (it names the other files); several give a "
                    "page with a result picker")
        ->required();
    cmd->add_option("-o,--output", o->output, "the HTML file")->required();
    cmd->add_option("--truth", o->truth,
                    "cloud whose change field is the output's truth (default: the detect run's "
                    "scan, when it has a change field, as mapdiff simulate writes)");
    cmd->add_option("--reference-truth", o->reference_truth,
                    "cloud whose change field is the reference's truth (default: the detect run's "
                    "reference, when it has one)");
    cmd->add_flag("--no-truth", o->no_truth, "no metrics or curves, even when truth is at hand");
    cmd->add_option("--max-points", o->max_points,
                    "points embedded per result; changed points are kept first")
        ->check(CLI::Range(std::size_t{1}, std::size_t{50'000'000}));
    return [o] { return run_report(*o); };
}

std::function<int()> add_render(CLI::App& app) {
    auto o = std::make_shared<ReportOptions>();
    CLI::App* cmd = app.add_subcommand(
        "render", "a PNG: top-down and perspective views of a detect result side by side");
    cmd->add_option("result", o->results, "JSON of `mapdiff detect --report`")
        ->required()
        ->expected(1);
    cmd->add_option("-o,--output", o->output, "the PNG file")->required();
    cmd->add_option("--width", o->width, "width of each view in pixels")
        ->check(CLI::Range(16, 8192));
    cmd->add_option("--height", o->height, "height in pixels")->check(CLI::Range(16, 8192));
    return [o] { return run_render(*o); };
}

}  // namespace mapdiff::cli
