#pragma once
// Threshold sweeps over per-point change scores: precision-recall and ROC curves, average
// precision and ROC AUC. A point is predicted changed at threshold t when score >= t, so all
// points with equal score switch together (ties are never split).

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff {

// One operating point: predicted changed iff score >= threshold. NaN where undefined: recall and
// tpr with no changed points in the truth, fpr with no unchanged points. precision is always
// defined on a sweep's points (each threshold is a score, so at least one point is predicted).
struct CurvePoint {
    float threshold = 0.0f;
    double precision = 0.0;
    double recall = 0.0;  // == tpr
    double fpr = 0.0;
    double tpr = 0.0;
};

// One point per distinct finite-or-infinite score, in descending threshold order (recall and fpr
// non-decreasing; the last point predicts every counted point, so tpr == fpr == 1). NaN scores
// and entries with valid[i] == 0 are skipped; an empty `valid` means all valid. When there are
// more distinct scores than max_points (> 0), the points are decimated evenly by index, always
// keeping the first and the last; max_points == 0 keeps all. Sorting once: O(n log n).
// Error when the sizes differ. No counted points: an empty curve.
Expected<std::vector<CurvePoint>> sweep(std::span<const float> scores,
                                        std::span<const std::uint8_t> truth,
                                        std::span<const std::uint8_t> valid = {},
                                        std::size_t max_points = 0);

// Over a curve from sweep() (exact on an undecimated one, max_points == 0; an approximation on a
// decimated one):
// Average precision, the step sum over the curve of (R_k - R_{k-1}) * P_k with R_0 = 0, without
// interpolation (as scikit-learn). NaN when the curve is empty or recall is undefined.
double average_precision(std::span<const CurvePoint> curve);
// Area under the ROC curve by trapezoids, starting from (fpr, tpr) = (0, 0). Equal to the
// probability that a changed point outscores an unchanged one, ties counting one half; all-equal
// scores give 0.5. NaN when the curve is empty or fpr or tpr is undefined.
double roc_auc(std::span<const CurvePoint> curve);

// Convenience: exact values from the scores (an undecimated sweep). Error when the sizes differ.
Expected<double> average_precision(std::span<const float> scores,
                                   std::span<const std::uint8_t> truth,
                                   std::span<const std::uint8_t> valid = {});
Expected<double> roc_auc(std::span<const float> scores,
                         std::span<const std::uint8_t> truth,
                         std::span<const std::uint8_t> valid = {});

}  // namespace mapdiff
