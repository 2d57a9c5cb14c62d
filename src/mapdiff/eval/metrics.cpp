#include "mapdiff/eval/metrics.hpp"

#include <cmath>
#include <map>

namespace mapdiff {
namespace {

// Built by append: GCC 12 warns (-Wrestrict, falsely) on "literal" + std::string.
Error size_mismatch(
    const char* what, const char* a, std::size_t na, const char* b, std::size_t nb) {
    std::string msg(what);
    msg.append(": ").append(a).append(" has ").append(std::to_string(na));
    msg.append(" entries but ").append(b).append(" has ").append(std::to_string(nb));
    return make_error(std::move(msg));
}

// 0/0 is the only undefined case any of these ratios meets; a zero denominator means it.
double ratio(double num, double den) {
    return den > 0.0 ? num / den : kUndefined;
}

// kappa = (po - pe) / (1 - pe) rewritten over counts, 2(tp tn - fn fp) / (pp tn' + tp' pn) with
// pp/pn the predicted and tp'/tn' the true class sizes. Same value, but no cancellation of
// nearly equal probabilities; long double keeps the products of large counts precise.
double cohen_kappa(const Confusion& c) {
    const long double tp = c.tp, fp = c.fp, fn = c.fn, tn = c.tn;
    const long double num = 2.0L * (tp * tn - fn * fp);
    const long double den = (tp + fp) * (fp + tn) + (tp + fn) * (fn + tn);
    // den == 0 exactly when pe == 1 (both raters single-class and equal) or n == 0.
    return den > 0.0L ? static_cast<double>(num / den) : kUndefined;
}

}  // namespace

Expected<Confusion> confusion(std::span<const std::uint8_t> predicted,
                              std::span<const std::uint8_t> truth) {
    return confusion(predicted, truth, {});
}

Expected<Confusion> confusion(std::span<const std::uint8_t> predicted,
                              std::span<const std::uint8_t> truth,
                              std::span<const std::uint8_t> valid) {
    if (predicted.size() != truth.size())
        return size_mismatch("confusion", "prediction", predicted.size(), "truth", truth.size());
    if (!valid.empty() && valid.size() != truth.size())
        return size_mismatch("confusion", "valid mask", valid.size(), "truth", truth.size());
    Confusion c;
    for (std::size_t i = 0; i < truth.size(); ++i) {
        if (!valid.empty() && valid[i] == 0) continue;
        const bool p = predicted[i] != 0, t = truth[i] != 0;
        if (p && t)
            ++c.tp;
        else if (p)
            ++c.fp;
        else if (t)
            ++c.fn;
        else
            ++c.tn;
    }
    return c;
}

Metrics metrics(const Confusion& c) {
    const double tp = static_cast<double>(c.tp), fp = static_cast<double>(c.fp);
    const double fn = static_cast<double>(c.fn), tn = static_cast<double>(c.tn);
    Metrics m;
    m.precision = ratio(tp, tp + fp);
    m.recall = ratio(tp, tp + fn);
    m.f1 = ratio(2.0 * tp, 2.0 * tp + fp + fn);
    m.iou = ratio(tp, tp + fp + fn);
    m.accuracy = ratio(tp + tn, tp + fp + fn + tn);
    m.kappa = cohen_kappa(c);
    m.sa = ratio(tn, tn + fp);
    m.da = m.recall;
    m.aa = std::sqrt(m.sa * m.da);  // NaN propagates
    // sa + da == 0 means both are 0: the harmonic mean's limit is 0. NaN + x is NaN, not > 0.
    const double sum = m.sa + m.da;
    m.ha = sum > 0.0 ? 2.0 * m.sa * m.da / sum : (sum == 0.0 ? 0.0 : kUndefined);
    m.tp = c.tp;
    m.fp = c.fp;
    m.fn = c.fn;
    m.tn = c.tn;
    return m;
}

std::vector<std::pair<std::string, double>> metrics_table(const Metrics& m) {
    return {{"kappa", m.kappa},
            {"precision", m.precision},
            {"recall", m.recall},
            {"f1", m.f1},
            {"iou", m.iou},
            {"accuracy", m.accuracy},
            {"sa", m.sa},
            {"da", m.da},
            {"aa", m.aa},
            {"ha", m.ha},
            {"tp", static_cast<double>(m.tp)},
            {"fp", static_cast<double>(m.fp)},
            {"fn", static_cast<double>(m.fn)},
            {"tn", static_cast<double>(m.tn)}};
}

Expected<DetectionRate> detection_rate(std::span<const std::int32_t> object_id_per_point,
                                       std::span<const std::uint8_t> predicted) {
    if (object_id_per_point.size() != predicted.size())
        return size_mismatch("detection_rate", "object ids", object_id_per_point.size(),
                             "prediction", predicted.size());
    // An ordered map gives the ascending-id order for free; objects are few.
    std::map<std::int32_t, ObjectDetection> by_id;
    for (std::size_t i = 0; i < predicted.size(); ++i) {
        const std::int32_t id = object_id_per_point[i];
        if (id < 0) continue;
        ObjectDetection& o = by_id[id];
        o.id = id;
        ++o.points;
        if (predicted[i] != 0) ++o.changed_points;
    }
    DetectionRate r;
    r.objects.reserve(by_id.size());
    for (auto& [id, o] : by_id) {
        o.detected = o.changed_points > 0;
        r.detected += o.detected ? 1 : 0;
        r.objects.push_back(o);
    }
    r.rate = ratio(static_cast<double>(r.detected), static_cast<double>(r.objects.size()));
    return r;
}

}  // namespace mapdiff
