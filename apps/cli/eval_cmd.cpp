// mapdiff eval: point-by-point comparison of a prediction's change field with a truth's.

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/eval/cloud_eval.hpp"

namespace mapdiff::cli {

namespace {

struct EvalOptions {
    std::string prediction;
    std::string truth;
    std::string prediction_field = "change";
    std::string truth_field = "change";
    std::string output;
};

nlohmann::json metrics_json(const Metrics& m) {
    nlohmann::json out;
    for (const auto& [name, value] : metrics_table(m)) {
        if (name == "tp" || name == "fp" || name == "fn" || name == "tn")
            out[name] = static_cast<std::uint64_t>(value);
        else if (std::isnan(value))
            out[name] = nullptr;  // undefined (e.g. precision with nothing predicted)
        else
            out[name] = value;
    }
    return out;
}

int run_eval(const EvalOptions& o) {
    const PointCloud prediction = load_cloud(o.prediction);
    const PointCloud truth = load_cloud(o.truth);
    auto e = evaluate_clouds(prediction, truth, o.prediction, o.truth, o.prediction_field,
                             o.truth_field);
    if (!e) throw Failure(e.error().message);
    nlohmann::json out = metrics_json(e->metrics);
    out["points"] = e->points;
    out["evaluated_points"] = e->evaluated_points;
    const std::string text = out.dump(2) + "\n";
    if (!o.output.empty()) save_text(o.output, text);
    std::fputs(text.c_str(), stdout);
    return 0;
}

}  // namespace

std::function<int()> add_eval(CLI::App& app) {
    auto o = std::make_shared<EvalOptions>();
    CLI::App* cmd = app.add_subcommand("eval", "score a prediction against ground truth");
    cmd->add_option("--prediction", o->prediction, "cloud with the predicted change field")
        ->required();
    cmd->add_option("--truth", o->truth, "cloud with the true change field, same points in order")
        ->required();
    cmd->add_option("--prediction-field", o->prediction_field, "field to read as the prediction")
        ->capture_default_str();
    cmd->add_option("--truth-field", o->truth_field, "field to read as the truth")
        ->capture_default_str();
    cmd->add_option("--output", o->output, "also write the JSON here");
    return [o] { return run_eval(*o); };
}

}  // namespace mapdiff::cli
