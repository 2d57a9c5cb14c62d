// Ground removal (ground.cpp) against the implementation it replaced, kept below verbatim as
// the oracle (commit ef24eda): the same labels, bit for bit, on random scans (NaN and infinite
// points, points at the sensor and above it, directions on and next to every sector boundary,
// tied heights, far outliers, other settings) and on simulated scans, at one thread and several;
// and its two steps against their definitions: the sector by atan2f (std::atan2 of floats), the
// ground height by std::nth_element.

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <span>
#include <vector>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/methods/ground.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;
using namespace mapdiff::occupancy;

namespace reference {

// ---- The replaced implementation, verbatim (only its namespace differs). ----

struct Line {
    double m = 0, b = 0;            // z = m r + b
    double r_begin = 0, r_end = 0;  // prototypes' range span
    double at(double r) const { return m * r + b; }
};

// Least-squares line through (r, z) with its RMS error.
struct LineFit {
    double n = 0, sr = 0, sz = 0, srr = 0, srz = 0, szz = 0;
    void add(double r, double z) {
        n += 1;
        sr += r;
        sz += z;
        srr += r * r;
        srz += r * z;
        szz += z * z;
    }
    bool solve(Line& line, double& rmse) const {
        const double det = n * srr - sr * sr;
        if (n < 2 || det <= 1e-12) return false;
        line.m = (n * srz - sr * sz) / det;
        line.b = (sz - line.m * sr) / n;
        // sum (z - m r - b)^2 from the sums.
        const double sse = szz - 2 * line.m * srz - 2 * line.b * sz + line.m * line.m * srr +
                           2 * line.m * line.b * sr + n * line.b * line.b;
        rmse = std::sqrt(std::max(0.0, sse) / n);
        return true;
    }
};

struct Prototype {
    double r, z;
};

// Ground lines of one sector from its prototypes (sorted by range).
std::vector<Line> ground_lines(const std::vector<Prototype>& protos,
                               double ground_z,
                               const GroundConfig& c) {
    std::vector<Line> lines;
    std::size_t i = 0;
    bool have_prev = false;
    Line prev;
    while (i < protos.size()) {
        // A line must connect to the ground: under the sensor or at the previous line's end.
        const Prototype& first = protos[i];
        const double expected = have_prev ? prev.at(first.r) : ground_z;
        const double gate = have_prev ? c.max_step_m : c.max_start_height_m;
        if (std::abs(first.z - expected) > gate) {
            ++i;
            continue;
        }
        LineFit fit;
        fit.add(first.r, first.z);
        Line line;
        line.m = have_prev ? prev.m : 0.0;
        line.b = first.z - line.m * first.r;
        line.r_begin = line.r_end = first.r;
        std::size_t j = i + 1;
        for (; j < protos.size(); ++j) {
            if (std::abs(protos[j].z - line.at(protos[j].r)) > c.max_step_m) break;
            LineFit trial = fit;
            trial.add(protos[j].r, protos[j].z);
            Line candidate;
            double rmse = 0;
            if (trial.solve(candidate, rmse)) {
                if (std::abs(candidate.m) > c.max_slope || rmse > c.max_rmse_m) break;
                candidate.r_begin = line.r_begin;
                line = candidate;
            }
            fit = trial;
            line.r_end = protos[j].r;
        }
        lines.push_back(line);
        prev = line;
        have_prev = true;
        i = j;
    }
    return lines;
}

std::vector<std::uint8_t> segment_ground(std::span<const Eigen::Vector3f> points,
                                         const Eigen::Vector3f& sensor,
                                         const GroundConfig& c,
                                         int threads) {
    std::vector<std::uint8_t> ground(points.size(), 0);
    const int segments = std::max(1, c.segments);
    const double two_pi = 2 * std::numbers::pi;
    // Ground height under the sensor.
    double ground_z = -c.sensor_height_m;
    if (std::isnan(ground_z)) {
        std::vector<float> z;
        z.reserve(points.size());
        for (const auto& p : points)
            if (is_finite(p)) z.push_back(p.z() - sensor.z());
        if (z.empty()) return ground;
        auto nth = z.begin() + static_cast<std::ptrdiff_t>(z.size() / 10);
        std::nth_element(z.begin(), nth, z.end());
        ground_z = *nth;
    }
    // Sector and bin of every point.
    std::vector<std::int32_t> sector(points.size(), -1);
    std::vector<std::vector<std::uint32_t>> members(static_cast<std::size_t>(segments));
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!is_finite(points[i])) continue;
        const Eigen::Vector3f d = points[i] - sensor;
        double a = std::atan2(d.y(), d.x()) + std::numbers::pi;
        auto s = static_cast<std::int32_t>(a / two_pi * segments);
        s = std::clamp(s, 0, segments - 1);
        sector[i] = s;
        members[static_cast<std::size_t>(s)].push_back(static_cast<std::uint32_t>(i));
    }
    parallel_for_chunks(
        static_cast<std::size_t>(segments), threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t s = begin; s < end; ++s) {
                const auto& idx = members[s];
                if (idx.empty()) continue;
                // Prototype per bin: the lowest point.
                std::vector<std::pair<std::int64_t, Prototype>> bins;
                bins.reserve(idx.size());
                for (std::uint32_t i : idx) {
                    const Eigen::Vector3f d = points[i] - sensor;
                    const double r = std::hypot(d.x(), d.y());
                    bins.push_back({static_cast<std::int64_t>(r / c.bin_size_m), {r, d.z()}});
                }
                std::sort(bins.begin(), bins.end(), [](const auto& a, const auto& b) {
                    return a.first != b.first ? a.first < b.first : a.second.z < b.second.z;
                });
                std::vector<Prototype> protos;
                for (std::size_t k = 0; k < bins.size(); ++k)
                    if (k == 0 || bins[k].first != bins[k - 1].first)
                        protos.push_back(bins[k].second);
                const std::vector<Line> lines = ground_lines(protos, ground_z, c);
                if (lines.empty()) continue;
                for (std::uint32_t i : idx) {
                    const Eigen::Vector3f d = points[i] - sensor;
                    const double r = std::hypot(d.x(), d.y());
                    // The line covering r, else the nearest one by range.
                    const Line* best = nullptr;
                    double gap = std::numeric_limits<double>::infinity();
                    for (const Line& l : lines) {
                        const double g =
                            r < l.r_begin ? l.r_begin - r : (r > l.r_end ? r - l.r_end : 0.0);
                        if (g < gap) {
                            gap = g;
                            best = &l;
                        }
                    }
                    // Beyond two bins from any ground line nothing is known about the ground.
                    ground[i] = gap <= 2 * c.bin_size_m &&
                                std::abs(d.z() - best->at(r)) <= c.max_distance_m;
                }
            }
        },
        1);
    return ground;
}

}  // namespace reference

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

// The reference's sector of a point, as it computes it.
std::int32_t reference_sector(const Eigen::Vector3f& p,
                              const Eigen::Vector3f& sensor,
                              int segments) {
    if (!is_finite(p)) return -1;
    segments = std::max(1, segments);
    const double two_pi = 2 * std::numbers::pi;
    const Eigen::Vector3f d = p - sensor;
    double a = std::atan2(d.y(), d.x()) + std::numbers::pi;
    auto s = static_cast<std::int32_t>(a / two_pi * segments);
    return std::clamp(s, 0, segments - 1);
}

// A direction at angle a (double) from the sensor, range r, as floats.
Eigen::Vector3f at_angle(const Eigen::Vector3f& sensor, double a, double r, float z) {
    return {static_cast<float>(sensor.x() + r * std::cos(a)),
            static_cast<float>(sensor.y() + r * std::sin(a)), z};
}

struct ScanSpec {
    std::size_t points = 20000;
    int segments = 360;      // whose boundaries get points on and next to them
    bool quantised = false;  // heights and positions on a 1 cm grid: ties in every bin
    bool odd = true;         // NaN, infinite, at-sensor, axis and far points
    Eigen::Vector3f sensor{0.3f, -0.2f, 1.8f};
};

// A ground-vehicle-like scan: sloped, bumpy ground with boxes on it, plus the odd points.
std::vector<Eigen::Vector3f> random_scan(std::mt19937& rng, const ScanSpec& spec) {
    std::uniform_real_distribution<double> u(0, 1);
    std::normal_distribution<double> noise(0, 0.02);
    const Eigen::Vector3f s = spec.sensor;
    const double slope_x = 0.05 * (u(rng) - 0.5), slope_y = 0.05 * (u(rng) - 0.5);
    auto ground_at = [&](float x, float y) {
        return static_cast<float>(s.z() - 1.8 + slope_x * (x - s.x()) + slope_y * (y - s.y()) +
                                  0.1 * std::sin(0.7 * x) * std::cos(0.5 * y));
    };
    std::vector<Eigen::Vector3f> pts;
    pts.reserve(spec.points);
    const int segments = std::max(1, spec.segments);
    while (pts.size() < spec.points) {
        const double kind = u(rng);
        Eigen::Vector3f p;
        const double r = 0.3 + 40 * u(rng) * u(rng);
        if (kind < 0.6) {  // ground
            p = at_angle(s, 2 * std::numbers::pi * u(rng), r, 0);
            p.z() = ground_at(p.x(), p.y()) + static_cast<float>(noise(rng));
        } else if (kind < 0.8) {  // obstacles up to 2.5 m
            p = at_angle(s, 2 * std::numbers::pi * u(rng), r, 0);
            p.z() = ground_at(p.x(), p.y()) + static_cast<float>(2.5 * u(rng));
        } else if (kind < 0.95) {  // on a sector boundary, or off it by up to 2^-30 .. 0.5 rad
            const int k = static_cast<int>(u(rng) * (segments + 1));
            const double off =
                u(rng) < 0.3 ? 0.0 : std::ldexp(u(rng) - 0.5, -static_cast<int>(u(rng) * 30));
            p = at_angle(s, 2 * std::numbers::pi * k / segments - std::numbers::pi + off, r, 0);
            p.z() = ground_at(p.x(), p.y()) + static_cast<float>(noise(rng));
        } else if (!spec.odd) {
            continue;
        } else {
            const int odd = static_cast<int>(u(rng) * 8);
            p = at_angle(s, 2 * std::numbers::pi * u(rng), r, ground_at(s.x(), s.y()));
            if (odd == 0) p.x() = kNaN;
            if (odd == 1) p.z() = u(rng) < 0.5 ? kInf : -kInf;
            if (odd == 2) p = s;                      // at the sensor
            if (odd == 3) p.head<2>() = s.head<2>();  // above or below it
            if (odd == 4) p.x() = s.x();              // on the y axis through it
            if (odd == 5) p.y() = s.y();              // on the x axis
            if (odd == 6) p = at_angle(s, 2 * std::numbers::pi * u(rng), 1e4 * u(rng), p.z());
            if (odd == 7) p.head<2>() = s.head<2>() + Eigen::Vector2f(1e-30f, -1e-30f);
        }
        if (spec.quantised && is_finite(p))
            for (int a = 0; a < 3; ++a) p[a] = std::round(p[a] * 100) / 100;
        pts.push_back(p);
    }
    std::shuffle(pts.begin(), pts.end(), rng);
    return pts;
}

// Labels of segment_ground at 1, 2 and 4 threads against the reference's.
void expect_reference_labels(std::span<const Eigen::Vector3f> pts,
                             const Eigen::Vector3f& sensor,
                             const GroundConfig& c,
                             std::size_t* ground_count = nullptr) {
    const std::vector<std::uint8_t> want = reference::segment_ground(pts, sensor, c, 1);
    for (int threads : {1, 2, 4}) {
        const std::vector<std::uint8_t> got = segment_ground(pts, sensor, c, threads);
        ASSERT_EQ(got.size(), want.size());
        std::size_t differ = 0, first = got.size();
        for (std::size_t i = 0; i < got.size(); ++i)
            if (got[i] != want[i]) {
                ++differ;
                first = std::min(first, i);
            }
        EXPECT_EQ(differ, 0u) << "threads " << threads << ", first at point " << first;
    }
    if (ground_count) *ground_count = std::count(want.begin(), want.end(), 1);
}

}  // namespace

TEST(GroundSectors, SameAsAtan2OnBoundariesAndRandomDirections) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(0, 1);
    for (int segments : {-3, 1, 2, 3, 4, 5, 7, 36, 360, 361, 1000, 65536, 70000}) {
        const Eigen::Vector3f sensor =
            segments % 2 ? Eigen::Vector3f(0.3f, -0.2f, 1.8f) : Eigen::Vector3f::Zero();
        const int s = std::max(1, segments);
        std::vector<Eigen::Vector3f> pts;
        for (int k = 0; k <= std::min(s, 4000); ++k) {
            const int b = s <= 4000 ? k : static_cast<int>(u(rng) * (s + 1));
            const double a = 2 * std::numbers::pi * b / s - std::numbers::pi;
            for (double r : {1e-3, 0.7, 13.0, 1e5})
                for (int e = 60; e >= 0; e -= 3)  // off the boundary by 2^-e rad, either side
                    for (double sign : {-1.0, 0.0, 1.0})
                        pts.push_back(at_angle(sensor, a + sign * std::ldexp(1.0, -e), r, 0));
        }
        for (int i = 0; i < 200000; ++i)
            pts.push_back(at_angle(sensor, 2 * std::numbers::pi * u(rng), 50 * u(rng), 0));
        // Axes, zeros of both signs, the sensor itself, tiny and huge offsets, non-finite.
        for (float x : {0.0f, -0.0f, 1e-38f, -1e-38f, 1e-45f, 1.0f, -1.0f, 3e38f, -3e38f})
            for (float y : {0.0f, -0.0f, 1e-38f, -1e-38f, 1e-45f, 1.0f, -1.0f, 3e38f, -3e38f})
                pts.push_back(sensor + Eigen::Vector3f(x, y, 0));
        pts.push_back({kNaN, 0, 0});
        pts.push_back({0, kInf, 0});
        const std::vector<std::int32_t> got = detail::ground_sectors(pts, sensor, segments);
        std::size_t differ = 0;
        for (std::size_t i = 0; i < pts.size(); ++i)
            differ += got[i] != reference_sector(pts[i], sensor, segments);
        EXPECT_EQ(differ, 0u) << segments << " segments, " << pts.size() << " points";
    }
}

TEST(GroundHeight, TenthPercentileIsNthElementsValue) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(0, 1);
    for (int trial = 0; trial < 300; ++trial) {
        const std::size_t n = trial < 200 ? 1 + trial : 1 + static_cast<std::size_t>(u(rng) * 2e5);
        std::vector<float> z(n);
        const int kind = trial % 4;
        for (float& v : z) {
            const double w = u(rng);
            if (kind == 0) v = static_cast<float>(10 * (u(rng) - 0.7));  // distinct
            if (kind == 1) v = std::round(static_cast<float>(100 * (u(rng) - 0.7))) / 100;  // ties
            if (kind == 2) v = w < 0.3 ? 0.0f : (w < 0.6 ? -0.0f : static_cast<float>(w - 0.8));
            if (kind == 3)
                v = w < 0.1 ? -kInf
                            : (w < 0.2 ? kInf
                                       : std::bit_cast<float>(
                                             static_cast<std::uint32_t>(u(rng) * 4294967295.0)));
            if (kind == 3 && std::isnan(v)) v = 1.0f;
        }
        std::vector<float> sorted = z;
        std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(n / 10),
                         sorted.end());
        const float want = sorted[n / 10];
        const float got = detail::tenth_percentile(z);
        // Equal as values; a zero's sign may differ (it changes no label: see nth_height).
        EXPECT_TRUE(got == want && (want == 0 || std::bit_cast<std::uint32_t>(got) ==
                                                     std::bit_cast<std::uint32_t>(want)))
            << "trial " << trial << ": " << got << " against " << want;
    }
    // A sample that misses rank k: every sampled place (i n / 2048) holds a large value.
    {
        const std::size_t n = 1 << 17;
        std::vector<float> z(n);
        for (std::size_t i = 0; i < n; ++i) z[i] = static_cast<float>(u(rng));
        for (std::size_t i = 0; i < 2048; ++i) z[i * n / 2048] = 100.0f + static_cast<float>(i);
        std::vector<float> sorted = z;
        std::nth_element(sorted.begin(), sorted.begin() + n / 10, sorted.end());
        EXPECT_EQ(detail::tenth_percentile(z), sorted[n / 10]);
    }
    // A NaN height (a NaN sensor): std::nth_element's own order.
    std::vector<float> z = {kNaN, 1, 2, kNaN, -1, 0.5f, 3, kNaN, 4, 5, 6, -2};
    std::vector<float> sorted = z;
    std::nth_element(sorted.begin(), sorted.begin() + 1, sorted.end());
    EXPECT_EQ(std::bit_cast<std::uint32_t>(detail::tenth_percentile(z)),
              std::bit_cast<std::uint32_t>(sorted[1]));
}

TEST(GroundSegmentation, SameLabelsAsTheReferenceOnRandomScans) {
    std::mt19937 rng(3);
    std::size_t total = 0, ground = 0;
    for (int trial = 0; trial < 24; ++trial) {
        ScanSpec spec;
        spec.quantised = trial % 3 == 1;
        spec.odd = trial % 4 != 3;
        spec.points = trial % 5 == 0 ? 60000 : 8000;
        if (trial % 2) spec.sensor = Eigen::Vector3f::Zero();  // zeros of either sign
        GroundConfig c;
        switch (trial % 8) {
            case 1:
                c.sensor_height_m = 1.8;
                break;
            case 2:
                c.segments = 36, c.bin_size_m = 2.0, c.max_slope = 1.0;
                break;
            case 3:
                c.segments = 3, c.bin_size_m = 0.1;
                break;
            case 4:
                c.segments = 1;
                break;
            case 5:
                c.segments = 1000, c.max_distance_m = 0.3, c.max_rmse_m = 0.2;
                break;
            case 6:
                c.segments = 70000;
                break;
            case 7:
                c.bin_size_m = -0.25;
                break;  // every range in a negative bin
            default:
                break;
        }
        spec.segments = c.segments;
        const std::vector<Eigen::Vector3f> pts = random_scan(rng, spec);
        std::size_t g = 0;
        SCOPED_TRACE("trial " + std::to_string(trial));
        expect_reference_labels(pts, spec.sensor, c, &g);
        total += pts.size();
        ground += g;
    }
    // Both labels are well represented, so a wrong prototype or sector would show.
    EXPECT_GT(ground, total / 5);
    EXPECT_LT(ground, total * 4 / 5);
}

TEST(GroundSegmentation, SameLabelsAsTheReferenceOnSimulatedScans) {
    // The street (a road, sidewalks, cars; HDL-style scans) and the office (its tilting sweeps).
    for (const char* scenario : {"street", "office"}) {
        const sim::ScenarioSettings short_drive = {{"frames", "3"}};
        auto sim = sim::simulate_scenario(
            scenario, 2, std::string(scenario) == "street" ? short_drive : sim::ScenarioSettings{},
            RunContext{});
        ASSERT_TRUE(sim.ok()) << sim.error().message;
        for (std::size_t k = 0; k < sim->scans.size() && k < 3; ++k) {
            const auto& scan = sim->scans[k];
            const PointCloud world =
                transform_to_origin(scan.cloud, scan.estimated_pose, sim->reference.origin);
            const Eigen::Vector3f sensor =
                (scan.estimated_pose.translation() - sim->reference.origin).cast<float>();
            // Dropouts as NaN among the returns.
            std::vector<Eigen::Vector3f> pts = world.points;
            for (std::size_t i = 0; i < pts.size(); i += 37) pts[i].x() = kNaN;
            // The estimated ground height, and one set 5 cm above it.
            std::vector<float> heights;
            for (const auto& p : pts)
                if (is_finite(p)) heights.push_back(p.z() - sensor.z());
            const double set_m = 0.05 - detail::tenth_percentile(heights);
            for (double height : {std::numeric_limits<double>::quiet_NaN(), set_m}) {
                GroundConfig c;
                c.sensor_height_m = height;
                std::size_t g = 0;
                SCOPED_TRACE(std::string(scenario) + " scan " + std::to_string(k));
                expect_reference_labels(pts, sensor, c, &g);
                EXPECT_GT(g, pts.size() / 50);
            }
        }
    }
}
