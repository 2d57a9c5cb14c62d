#include "mapdiff/eval/curves.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

namespace mapdiff {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double ratio(double num, double den) {
    return den > 0.0 ? num / den : kNaN;
}

Error size_mismatch(const char* what, std::size_t na, std::size_t nb) {
    // Built by append: GCC 12 warns (-Wrestrict, falsely) on "literal" + std::string.
    std::string msg("sweep: ");
    msg.append(what).append(" has ").append(std::to_string(na));
    msg.append(" entries but the scores have ").append(std::to_string(nb));
    return make_error(std::move(msg));
}

// The counted (score, changed) pairs, highest score first.
std::vector<std::pair<float, bool>> sorted_pairs(std::span<const float> scores,
                                                 std::span<const std::uint8_t> truth,
                                                 std::span<const std::uint8_t> valid) {
    std::vector<std::pair<float, bool>> pairs;
    pairs.reserve(scores.size());
    for (std::size_t i = 0; i < scores.size(); ++i) {
        if (std::isnan(scores[i]) || (!valid.empty() && valid[i] == 0)) continue;
        pairs.emplace_back(scores[i], truth[i] != 0);
    }
    // Only the score orders: pairs of equal score form one group whatever their labels.
    std::sort(pairs.begin(), pairs.end(),
              [](const auto& a, const auto& b) { return a.first > b.first; });
    return pairs;
}

// Walks the sorted pairs one group of equal scores at a time, emitting the operating point after
// each group has switched to "changed".
std::vector<CurvePoint> full_curve(const std::vector<std::pair<float, bool>>& pairs) {
    std::uint64_t positives = 0;
    for (const auto& p : pairs) positives += p.second ? 1 : 0;
    const double pos = static_cast<double>(positives);
    const double neg = static_cast<double>(pairs.size() - positives);

    std::vector<CurvePoint> curve;
    std::uint64_t tp = 0, fp = 0;
    for (std::size_t i = 0; i < pairs.size();) {
        const float threshold = pairs[i].first;
        for (; i < pairs.size() && pairs[i].first == threshold; ++i) ++(pairs[i].second ? tp : fp);
        CurvePoint c;
        c.threshold = threshold;
        c.precision = ratio(static_cast<double>(tp), static_cast<double>(tp + fp));
        c.tpr = c.recall = ratio(static_cast<double>(tp), pos);
        c.fpr = ratio(static_cast<double>(fp), neg);
        curve.push_back(c);
    }
    return curve;
}

// Evenly spaced by index, first and last kept; rounding keeps the picks distinct and increasing
// because the step (m - 1) / (k - 1) exceeds 1 when m > k.
std::vector<CurvePoint> decimate(const std::vector<CurvePoint>& curve, std::size_t max_points) {
    const std::size_t m = curve.size();
    if (max_points == 0 || m <= max_points) return curve;
    if (max_points == 1) return {curve.back()};
    std::vector<CurvePoint> out;
    out.reserve(max_points);
    const double step = static_cast<double>(m - 1) / static_cast<double>(max_points - 1);
    for (std::size_t k = 0; k < max_points; ++k)
        out.push_back(curve[static_cast<std::size_t>(std::llround(step * static_cast<double>(k)))]);
    return out;
}

}  // namespace

Expected<std::vector<CurvePoint>> sweep(std::span<const float> scores,
                                        std::span<const std::uint8_t> truth,
                                        std::span<const std::uint8_t> valid,
                                        std::size_t max_points) {
    if (truth.size() != scores.size()) return size_mismatch("truth", truth.size(), scores.size());
    if (!valid.empty() && valid.size() != scores.size())
        return size_mismatch("valid mask", valid.size(), scores.size());
    return decimate(full_curve(sorted_pairs(scores, truth, valid)), max_points);
}

double average_precision(std::span<const CurvePoint> curve) {
    if (curve.empty()) return kNaN;
    double ap = 0.0, prev_recall = 0.0;
    for (const CurvePoint& c : curve) {
        ap += (c.recall - prev_recall) * c.precision;  // NaN recall makes the sum NaN
        prev_recall = c.recall;
    }
    return ap;
}

double roc_auc(std::span<const CurvePoint> curve) {
    if (curve.empty()) return kNaN;
    double auc = 0.0, prev_fpr = 0.0, prev_tpr = 0.0;
    for (const CurvePoint& c : curve) {
        auc += (c.fpr - prev_fpr) * (c.tpr + prev_tpr) * 0.5;  // NaN propagates
        prev_fpr = c.fpr;
        prev_tpr = c.tpr;
    }
    return auc;
}

Expected<double> average_precision(std::span<const float> scores,
                                   std::span<const std::uint8_t> truth,
                                   std::span<const std::uint8_t> valid) {
    auto curve = sweep(scores, truth, valid, 0);
    if (!curve) return curve.error();
    return average_precision(*curve);
}

Expected<double> roc_auc(std::span<const float> scores,
                         std::span<const std::uint8_t> truth,
                         std::span<const std::uint8_t> valid) {
    auto curve = sweep(scores, truth, valid, 0);
    if (!curve) return curve.error();
    return roc_auc(*curve);
}

}  // namespace mapdiff
