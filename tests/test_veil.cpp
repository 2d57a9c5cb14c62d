// The veil (mixed-pixel) test of core/veil.hpp: against a brute-force pass over all pairs on
// random clouds, and on a hand-built edge whose mixed pixels are known by construction.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

#include "mapdiff/core/veil.hpp"

using namespace mapdiff;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// The rule of the header, pair by pair over every point.
std::vector<std::uint8_t> brute_force(const std::vector<Eigen::Vector3f>& points,
                                      const Eigen::Vector3f& sensor,
                                      const VeilConfig& c) {
    const auto cos_neighbour = static_cast<float>(std::cos(c.neighbour_deg * kDeg));
    const auto cos_min = static_cast<float>(std::cos(c.min_angle_deg * kDeg));
    std::vector<std::uint8_t> out(points.size(), 0);
    for (std::size_t i = 0; i < points.size(); ++i) {
        const Eigen::Vector3f di = points[i] - sensor;
        const float ri = di.norm();
        const Eigen::Vector3f ui = di / ri;
        // Neighbours by angle, nearest first, ties by index; the eight nearest are judged.
        std::vector<std::pair<float, std::size_t>> near;
        for (std::size_t j = 0; j < points.size(); ++j) {
            const Eigen::Vector3f dj = points[j] - sensor;
            const float dot = ui.dot(dj / dj.norm());
            if (j != i && dot >= cos_neighbour) near.emplace_back(-dot, j);
        }
        std::sort(near.begin(), near.end());
        if (near.size() > 8) near.resize(8);
        int veiling = 0, support = 0;
        for (const auto& [minus_dot, j] : near) {
            const Eigen::Vector3f dj = points[j] - sensor;
            const float rj = dj.norm();
            const Eigen::Vector3f uj = dj / rj;
            const bool i_near = ri <= rj;
            const Eigen::Vector3f near_p = i_near ? ri * ui : rj * uj;
            const Eigen::Vector3f far_p = i_near ? rj * uj : ri * ui;
            const Eigen::Vector3f un = i_near ? ui : uj;
            const Eigen::Vector3f seg = far_p - near_p;
            const float len = seg.norm();
            if (len > 1e-6f * std::max(ri, rj) && un.dot(seg) > cos_min * len)
                ++veiling;
            else
                ++support;
        }
        out[i] = veiling > 0 && support < 2;
    }
    return out;
}

Eigen::Vector3f ray(double az_deg, double el_deg) {
    const double a = az_deg * kDeg, e = el_deg * kDeg;
    return Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e))
        .cast<float>();
}

}  // namespace

TEST(Veil, MatchesBruteForceOnRandomClouds) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> az(-20, 20), el(-10, 10), range(1, 12), u(0, 1);
    for (int trial = 0; trial < 6; ++trial) {
        const Eigen::Vector3f sensor(0.3f * trial, -0.2f, 0.5f);
        std::vector<Eigen::Vector3f> points;
        // Clumps of rays at similar ranges (surfaces) and loose ones (mixed pixels, clutter).
        for (int k = 0; k < 120; ++k) {
            const double a0 = az(rng), e0 = el(rng), r0 = range(rng);
            const int n = 1 + static_cast<int>(u(rng) * 12);
            for (int m = 0; m < n; ++m)
                points.push_back(sensor + static_cast<float>(r0 + 0.3 * u(rng)) *
                                              ray(a0 + 1.5 * u(rng), e0 + 1.5 * u(rng)));
        }
        for (const VeilConfig c : {VeilConfig{1.0, 10.0}, VeilConfig{0.5, 20.0}}) {
            const std::vector<std::uint8_t> all(points.size(), 1);
            const auto fast = veiled_points(points, all, sensor, c, 1 + trial % 2);
            const auto slow = brute_force(points, sensor, c);
            ASSERT_EQ(fast, slow) << "trial " << trial << " neighbour " << c.neighbour_deg;
            EXPECT_EQ(veiled_points(points, sensor, c, 1), fast);  // every point tested
            std::size_t flagged = 0;
            for (auto v : slow) flagged += v;
            EXPECT_GT(flagged, 0u);  // the test means something
            EXPECT_LT(flagged, points.size());
        }
    }
}

TEST(Veil, OnlyTestedPointsAreFlaggedAndNonFiniteOnesAreSkipped) {
    const Eigen::Vector3f sensor(0, 0, 0);
    // A mixed pixel between two surfaces, all three on neighbouring rays.
    std::vector<Eigen::Vector3f> points{3.0f * ray(0, 0), 4.5f * ray(0.25, 0), 6.0f * ray(0.5, 0),
                                        Eigen::Vector3f::Constant(NAN)};
    const VeilConfig c;
    const auto all = veiled_points(points, std::vector<std::uint8_t>(4, 1), sensor, c, 1);
    EXPECT_EQ(all, (std::vector<std::uint8_t>{1, 1, 1, 0}));  // three lone points veil each other
    const auto one = veiled_points(points, std::vector<std::uint8_t>{0, 1, 0, 1}, sensor, c, 1);
    EXPECT_EQ(one, (std::vector<std::uint8_t>{0, 1, 0, 0}));
    const auto none = veiled_points(points, std::vector<std::uint8_t>(4, 0), sensor, c, 1);
    EXPECT_EQ(none, (std::vector<std::uint8_t>(4, 0)));
}

// A plate at 3 m in front of a wall at 6 m, seen on a 0.25 deg grid; the plate's edge pixels get
// a range in between, as a beam straddling both returns. Every such mixed pixel is flagged and no
// point of either surface is.
TEST(Veil, FlagsTheMixedPixelsOfAnEdgeAndNoSurfacePoint) {
    const Eigen::Vector3f sensor(0, 0, 0);
    std::vector<Eigen::Vector3f> points;
    std::vector<int> kind;  // 0 plate, 1 wall, 2 mixed
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.15, 0.85);
    const double step = 0.25;
    for (int i = -40; i <= 40; ++i)
        for (int j = -40; j <= 40; ++j) {
            const double a = i * step, e = j * step;
            const Eigen::Vector3f d = ray(a, e);
            // Range to the plane x = depth along this ray.
            const float plate = 3.0f / d.x(), wall = 6.0f / d.x();
            const bool on_plate = std::abs(i) <= 20 && std::abs(j) <= 20;
            const bool edge = on_plate && (std::abs(i) == 20 || std::abs(j) == 20);
            if (edge && (i + j) % 2 == 0) {
                points.push_back(static_cast<float>(plate + u(rng) * (wall - plate)) * d);
                kind.push_back(2);
            } else {
                points.push_back((on_plate ? plate : wall) * d);
                kind.push_back(on_plate ? 0 : 1);
            }
        }
    const auto v =
        veiled_points(points, std::vector<std::uint8_t>(points.size(), 1), sensor, VeilConfig{}, 2);
    std::size_t mixed = 0, caught = 0;
    for (std::size_t k = 0; k < points.size(); ++k) {
        if (kind[k] == 2) {
            ++mixed;
            caught += v[k];
        } else {
            EXPECT_EQ(v[k], 0) << "surface point " << k << " of kind " << kind[k];
        }
    }
    EXPECT_GT(mixed, 50u);
    EXPECT_EQ(caught, mixed);
}
