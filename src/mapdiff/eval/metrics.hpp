#pragma once
// Point-level scores of a binary change prediction against ground truth: the confusion matrix, the
// usual classification scores, Cohen's kappa (the "index of agreement" of the Gaussian-mixture
// paper) and the dynamic-map-benchmark scores SA/DA/AA/HA (Zhang et al., ITSC 2023).
//
// Convention for every per-point span: any nonzero value means "changed" (the positive class).
// Where a quantity is undefined (a 0/0) the value is NaN, never a made-up 0 or 1; the only
// exceptions are limits that are standard, documented at the field.

#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff {

// Positive = changed. tp: predicted changed and truly changed; fp: predicted changed, truly not;
// fn: predicted unchanged, truly changed; tn: both unchanged.
struct Confusion {
    std::uint64_t tp = 0;
    std::uint64_t fp = 0;
    std::uint64_t fn = 0;
    std::uint64_t tn = 0;

    std::uint64_t total() const { return tp + fp + fn + tn; }
    bool operator==(const Confusion&) const = default;
};

// Error when the sizes differ.
Expected<Confusion> confusion(std::span<const std::uint8_t> predicted,
                              std::span<const std::uint8_t> truth);
// Entries with valid[i] == 0 (e.g. NaN points) are left out. An empty `valid` means all valid;
// otherwise its size must match too.
Expected<Confusion> confusion(std::span<const std::uint8_t> predicted,
                              std::span<const std::uint8_t> truth,
                              std::span<const std::uint8_t> valid);

inline constexpr double kUndefined = std::numeric_limits<double>::quiet_NaN();

struct Metrics {
    // NaN when nothing is predicted changed (tp + fp == 0).
    double precision = kUndefined;
    // tp / (tp + fn); NaN when nothing is truly changed.
    double recall = kUndefined;
    // 2tp / (2tp + fp + fn), the count form of the harmonic mean of precision and recall: it is
    // defined (0) when precision or recall is undefined but some point was predicted or truly
    // changed (standard, and the limit of the harmonic mean). NaN only when tp + fp + fn == 0.
    double f1 = kUndefined;
    // Jaccard index of the changed class, tp / (tp + fp + fn); NaN when tp + fp + fn == 0.
    double iou = kUndefined;
    // (tp + tn) / n; NaN when n == 0.
    double accuracy = kUndefined;
    // Cohen's kappa (po - pe) / (1 - pe). NaN when pe == 1, which happens exactly when prediction
    // and truth both put every point in the same single class (then po == 1 too: 0/0), or n == 0.
    double kappa = kUndefined;
    // Static accuracy tn / (tn + fp): fraction of unchanged points kept. NaN with no unchanged
    // points in the truth.
    double sa = kUndefined;
    // Dynamic accuracy tp / (tp + fn) (equals recall). NaN with no changed points in the truth.
    double da = kUndefined;
    // Associated accuracy sqrt(sa * da); NaN when sa or da is.
    double aa = kUndefined;
    // Harmonic accuracy 2 sa da / (sa + da); NaN when sa or da is; 0 when sa == da == 0 (the
    // limit, as for F1).
    double ha = kUndefined;

    std::uint64_t tp = 0;
    std::uint64_t fp = 0;
    std::uint64_t fn = 0;
    std::uint64_t tn = 0;
};

Metrics metrics(const Confusion& c);

// Named values in a stable order (kappa, precision, recall, f1, iou, accuracy, sa, da, aa, ha,
// tp, fp, fn, tn) so the CLI, bench and bindings print the same names. NaN stays NaN: the
// printer decides how to write it (JSON has no NaN; null is the usual choice).
std::vector<std::pair<std::string, double>> metrics_table(const Metrics& m);

// Object-level detection: an object counts as found when any of its points is predicted changed
// (the NDT-classification paper's criterion). Ids < 0 are background and ignored.
struct ObjectDetection {
    std::int32_t id = 0;
    std::uint64_t points = 0;
    std::uint64_t changed_points = 0;  // of its points, how many are predicted changed
    bool detected = false;             // changed_points > 0
};

struct DetectionRate {
    std::vector<ObjectDetection> objects;  // one per object id, ascending id
    std::size_t detected = 0;
    double rate = kUndefined;  // detected / objects.size(); NaN when there are no objects
};

// Error when the sizes differ.
Expected<DetectionRate> detection_rate(std::span<const std::int32_t> object_id_per_point,
                                       std::span<const std::uint8_t> predicted);

}  // namespace mapdiff
