#include "mapdiff/eval/cloud_eval.hpp"

namespace mapdiff {

Expected<std::vector<std::uint8_t>> binary_labels(const Field& field) {
    std::vector<std::uint8_t> out(field.size());
    for (std::size_t i = 0; i < out.size(); ++i) {
        const double v = field.get(i);
        if (!(v == 0.0 || v == 1.0))
            return make_error("field '" + field.name + "' holds " + std::to_string(v) +
                              " at point " + std::to_string(i) + "; expected 0 or 1");
        out[i] = v != 0.0;
    }
    return out;
}

namespace {

Expected<std::vector<std::uint8_t>> labels(const PointCloud& cloud,
                                           std::string_view field,
                                           const std::string& name) {
    const Field* f = cloud.field(field);
    if (!f) {
        std::string message = name;
        message.append(": no field '").append(field).append("'");
        return make_error(std::move(message));
    }
    auto out = binary_labels(*f);
    if (!out) return make_error(name + ": " + out.error().message);
    return out;
}

}  // namespace

Expected<CloudEvaluation> evaluate_clouds(const PointCloud& prediction,
                                          const PointCloud& truth,
                                          const std::string& prediction_name,
                                          const std::string& truth_name,
                                          std::string_view prediction_field,
                                          std::string_view truth_field) {
    if (prediction.size() != truth.size())
        return make_error(prediction_name + ": " + std::to_string(prediction.size()) +
                          " points, but truth " + truth_name + " has " +
                          std::to_string(truth.size()) +
                          " (eval compares point by point, in order)");
    auto predicted = labels(prediction, prediction_field, prediction_name);
    if (!predicted) return predicted.error();
    auto actual = labels(truth, truth_field, truth_name);
    if (!actual) return actual.error();
    std::vector<std::uint8_t> valid(prediction.size());
    for (std::size_t i = 0; i < valid.size(); ++i) valid[i] = is_finite(prediction.points[i]);
    auto c = confusion(*predicted, *actual, valid);
    if (!c) return make_error(prediction_name + ": " + c.error().message);
    return CloudEvaluation{metrics(*c), prediction.size(), c->total()};
}

}  // namespace mapdiff
