#include "mapdiff/io/trajectory_lookup.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

namespace mapdiff::io {

namespace {

std::string seconds(double s) {
    char text[32];
    std::snprintf(text, sizeof text, "%.6g s", s);
    return text;
}

}  // namespace

std::string validate(const PoseLookupConfig& config) {
    if (!(config.tolerance_s >= 0) || !std::isfinite(config.tolerance_s))
        return "pose tolerance must be a finite number of seconds >= 0";
    if (!(config.exact_s >= 0) || !std::isfinite(config.exact_s))
        return "exact-match tolerance must be a finite number of seconds >= 0";
    return {};
}

std::vector<StampedPose> sorted_by_time(std::vector<StampedPose> poses) {
    std::stable_sort(poses.begin(), poses.end(),
                     [](const StampedPose& a, const StampedPose& b) { return a.time < b.time; });
    return poses;
}

Eigen::Isometry3d interpolate(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double f) {
    const Eigen::Quaterniond qa(a.linear()), qb(b.linear());
    Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
    out.linear() = qa.slerp(f, qb).normalized().toRotationMatrix();
    out.translation() = (1 - f) * a.translation() + f * b.translation();
    return out;
}

Expected<Eigen::Isometry3d> pose_at_time(std::span<const StampedPose> sorted,
                                         double t,
                                         const PoseLookupConfig& config) {
    if (sorted.empty()) return make_error("no poses");
    const auto after = std::lower_bound(sorted.begin(), sorted.end(), t,
                                        [](const StampedPose& p, double v) { return p.time < v; });
    const StampedPose* next = after != sorted.end() ? &*after : nullptr;
    const StampedPose* prev = after != sorted.begin() ? &*(after - 1) : nullptr;
    // Exact stamps first: the common case of poses written for each scan.
    if (next && next->time - t <= config.exact_s) return next->pose;
    if (prev && t - prev->time <= config.exact_s) return prev->pose;
    const double gap_prev = prev ? t - prev->time : INFINITY;
    const double gap_next = next ? next->time - t : INFINITY;
    if (gap_prev <= config.tolerance_s && gap_next <= config.tolerance_s)
        return interpolate(prev->pose, next->pose, gap_prev / (gap_prev + gap_next));
    const double nearest = std::min(gap_prev, gap_next);
    if (nearest <= config.tolerance_s) return gap_prev <= gap_next ? prev->pose : next->pose;
    std::string message("no pose within ");
    message.append(seconds(config.tolerance_s))
        .append(" (the nearest is ")
        .append(seconds(nearest))
        .append(" away)");
    return make_error(std::move(message));
}

}  // namespace mapdiff::io
