#pragma once
// `mapdiff eval` on clouds: a prediction's change field against a truth's, point by point, in
// order, for the CLI and the bindings alike.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/eval/metrics.hpp"

namespace mapdiff {

// A field read as labels: every value must be 0 or 1, or it is an error naming the field, the
// value and the point (the caller prefixes the file).
Expected<std::vector<std::uint8_t>> binary_labels(const Field& field);

struct CloudEvaluation {
    Metrics metrics;
    std::size_t points = 0;              // in the prediction (and the truth)
    std::uint64_t evaluated_points = 0;  // of those, the finite points of the prediction
};

// Errors start with `prediction_name` or `truth_name` (the file names, for the CLI): a missing
// field, a value other than 0 or 1, or clouds of different sizes.
Expected<CloudEvaluation> evaluate_clouds(const PointCloud& prediction,
                                          const PointCloud& truth,
                                          const std::string& prediction_name,
                                          const std::string& truth_name,
                                          std::string_view prediction_field = "change",
                                          std::string_view truth_field = "change");

}  // namespace mapdiff
