#include "mapdiff/methods/occupancy_features.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

namespace mapdiff::occupancy {

const std::array<std::string_view, kFeatureCount> kFeatureNames{
    "appearing",      "log_count", "d2_min",     "d2_max",       "d2_mean",        "d2_median",
    "d2_std",         "d2_p10",    "d2_p90",     "hist_peak_d2", "hist_peak_frac", "log_mean_d2",
    "extent_x",       "extent_y",  "extent_z",   "log_volume",   "log_density",    "var_z",
    "var_xy",         "eig1",      "eig2",       "eig3",         "linearity",      "planarity",
    "scattering",     "normal_z",  "range_mean", "range_var",    "range_min",      "azimuth_span",
    "elevation_span", "height"};

namespace {

// Linear interpolation between order statistics of sorted values.
double percentile(const std::vector<double>& sorted, double q) {
    const double at = q * static_cast<double>(sorted.size() - 1);
    const auto lo = static_cast<std::size_t>(std::floor(at));
    const std::size_t hi = std::min(lo + 1, sorted.size() - 1);
    return sorted[lo] + (at - static_cast<double>(lo)) * (sorted[hi] - sorted[lo]);
}

double variance(const std::vector<double>& v) {
    double mean = 0;
    for (double x : v) mean += x;
    mean /= static_cast<double>(v.size());
    double s = 0;
    for (double x : v) s += (x - mean) * (x - mean);
    return s / static_cast<double>(v.size());
}

// Span of angles on the circle: 2 pi minus the widest gap between sorted neighbours, so a
// cluster across the +-pi seam is narrow, as it is.
double circular_span(std::vector<double> a) {
    std::sort(a.begin(), a.end());
    double gap = a.front() + 2 * std::numbers::pi - a.back();
    for (std::size_t i = 1; i < a.size(); ++i) gap = std::max(gap, a[i] - a[i - 1]);
    return 2 * std::numbers::pi - gap;
}

struct DistanceStats {
    double min, max, mean, median, std, p10, p90, peak_d2, peak_frac, log_mean;
};

DistanceStats distance_stats(std::span<const float> d2) {
    std::vector<double> v(d2.begin(), d2.end());
    std::sort(v.begin(), v.end());
    DistanceStats s{};
    s.min = v.front();
    s.max = v.back();
    double sum = 0, log_sum = 0;
    std::array<int, 10> bins{};
    constexpr double kLo = 1.0, kHi = 5.0;  // log10 D^2: 10 to 100000
    for (double x : v) {
        sum += x;
        const double l = std::log10(std::max(x, 1e-6));
        log_sum += l;
        const int b = static_cast<int>((l - kLo) / (kHi - kLo) * 10.0);
        ++bins[static_cast<std::size_t>(std::clamp(b, 0, 9))];
    }
    const auto n = static_cast<double>(v.size());
    s.mean = sum / n;
    s.log_mean = log_sum / n;
    s.median = percentile(v, 0.5);
    s.std = std::sqrt(variance(v));
    s.p10 = percentile(v, 0.1);
    s.p90 = percentile(v, 0.9);
    const auto peak =
        static_cast<std::size_t>(std::max_element(bins.begin(), bins.end()) - bins.begin());
    s.peak_d2 = std::pow(10.0, kLo + (static_cast<double>(peak) + 0.5) * (kHi - kLo) / 10.0);
    s.peak_frac = bins[peak] / n;
    return s;
}

}  // namespace

std::array<float, kFeatureCount> cluster_features(std::span<const Eigen::Vector3f> points,
                                                  std::span<const float> d2,
                                                  const Eigen::Vector3f& sensor,
                                                  bool appearing) {
    const std::size_t n = points.size();
    const DistanceStats ds = distance_stats(d2);

    Eigen::Vector3d lo = points[0].cast<double>(), hi = lo, mean = Eigen::Vector3d::Zero();
    std::vector<double> range(n), azimuth(n), elevation(n);
    for (std::size_t i = 0; i < n; ++i) {
        const Eigen::Vector3d p = points[i].cast<double>();
        lo = lo.cwiseMin(p);
        hi = hi.cwiseMax(p);
        mean += p;
        const Eigen::Vector3d r = p - sensor.cast<double>();
        range[i] = r.norm();
        azimuth[i] = std::atan2(r.y(), r.x());
        elevation[i] = std::atan2(r.z(), r.head<2>().norm());
    }
    mean /= static_cast<double>(n);
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3f& q : points) {
        const Eigen::Vector3d d = q.cast<double>() - mean;
        cov += d * d.transpose();
    }
    cov /= static_cast<double>(n);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    const Eigen::Vector3d l = eig.eigenvalues().reverse().cwiseMax(0.0);  // largest first
    const double l_sum = l.sum();
    const bool shaped = n > 1 && l(0) > 0;

    const Eigen::Vector3d extent = hi - lo;
    const Eigen::Vector3d padded = extent.array() + 0.01;
    const double volume = padded.prod();
    std::sort(elevation.begin(), elevation.end());
    const double range_min = *std::min_element(range.begin(), range.end());
    double range_mean = 0;
    for (double r : range) range_mean += r;
    range_mean /= static_cast<double>(n);

    const std::array<double, kFeatureCount> f{
        appearing ? 1.0 : 0.0,
        std::log1p(static_cast<double>(n)),
        ds.min,
        ds.max,
        ds.mean,
        ds.median,
        ds.std,
        ds.p10,
        ds.p90,
        ds.peak_d2,
        ds.peak_frac,
        ds.log_mean,
        extent.x(),
        extent.y(),
        extent.z(),
        std::log10(volume),
        std::log10(static_cast<double>(n) / volume),
        cov(2, 2),
        cov(0, 0) + cov(1, 1),
        shaped ? l(0) / l_sum : 0.0,
        shaped ? l(1) / l_sum : 0.0,
        shaped ? l(2) / l_sum : 0.0,
        shaped ? (l(0) - l(1)) / l(0) : 0.0,
        shaped ? (l(1) - l(2)) / l(0) : 0.0,
        shaped ? l(2) / l(0) : 0.0,
        shaped ? std::abs(eig.eigenvectors().col(0).z()) : 0.0,
        range_mean,
        variance(range),
        range_min,
        circular_span(azimuth),
        elevation.back() - elevation.front(),
        mean.z() - sensor.z(),
    };
    std::array<float, kFeatureCount> out{};
    for (std::size_t i = 0; i < kFeatureCount; ++i) out[i] = static_cast<float>(f[i]);
    return out;
}

}  // namespace mapdiff::occupancy
