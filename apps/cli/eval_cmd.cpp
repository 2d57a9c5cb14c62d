// mapdiff eval: point-by-point comparison of a prediction's change field with a truth's.

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/eval/metrics.hpp"

namespace mapdiff::cli {

namespace {

struct EvalOptions {
    std::string prediction;
    std::string truth;
    std::string prediction_field = "change";
    std::string truth_field = "change";
    std::string output;
};

std::vector<std::uint8_t> labels(const PointCloud& cloud,
                                 const std::string& field,
                                 const std::string& file) {
    const Field* f = cloud.field(field);
    if (!f) throw Failure(file + ": no field '" + field + "'");
    std::vector<std::uint8_t> out(f->size());
    for (std::size_t i = 0; i < out.size(); ++i) {
        const double v = f->get(i);
        if (!(v == 0.0 || v == 1.0))
            throw Failure(file + ": field '" + field + "' holds " + std::to_string(v) +
                          " at point " + std::to_string(i) + "; expected 0 or 1");
        out[i] = v != 0.0;
    }
    return out;
}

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
    if (prediction.size() != truth.size())
        throw Failure(o.prediction + ": " + std::to_string(prediction.size()) +
                      " points, but truth " + o.truth + " has " + std::to_string(truth.size()) +
                      " (eval compares point by point, in order)");
    const auto predicted = labels(prediction, o.prediction_field, o.prediction);
    const auto actual = labels(truth, o.truth_field, o.truth);
    std::vector<std::uint8_t> valid(prediction.size());
    for (std::size_t i = 0; i < valid.size(); ++i) valid[i] = is_finite(prediction.points[i]);
    auto c = confusion(predicted, actual, valid);
    if (!c) throw Failure(o.prediction + ": " + c.error().message);
    nlohmann::json out = metrics_json(metrics(*c));
    out["points"] = prediction.size();
    out["evaluated_points"] = c->total();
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
