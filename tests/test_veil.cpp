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

// The rule of the header for point i, pair by pair over every point; the neighbours it veils
// with into `partners`.
bool brute_judge(const std::vector<Eigen::Vector3f>& points,
                 const Eigen::Vector3f& sensor,
                 const VeilConfig& c,
                 std::size_t i,
                 std::vector<std::size_t>* partners = nullptr) {
    const auto cos_neighbour = static_cast<float>(std::cos(c.neighbour_deg * kDeg));
    const auto cos_min = static_cast<float>(std::cos(c.min_angle_deg * kDeg));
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
        if (len > 1e-6f * std::max(ri, rj) && un.dot(seg) > cos_min * len) {
            ++veiling;
            if (partners) partners->push_back(j);
        } else {
            ++support;
        }
    }
    return veiling > 0 && support < 2;
}

std::vector<std::uint8_t> brute_force(const std::vector<Eigen::Vector3f>& points,
                                      const Eigen::Vector3f& sensor,
                                      const VeilConfig& c) {
    std::vector<std::uint8_t> out(points.size(), 0);
    for (std::size_t i = 0; i < points.size(); ++i) out[i] = brute_judge(points, sensor, c, i);
    return out;
}

// veil_surfaces by the header's words: of the partners that are not veiled, the nearest in range.
std::vector<std::int64_t> brute_surfaces(const std::vector<Eigen::Vector3f>& points,
                                         const Eigen::Vector3f& sensor,
                                         const VeilConfig& c) {
    const std::vector<std::uint8_t> veiled = brute_force(points, sensor, c);
    std::vector<std::int64_t> out(points.size(), -1);
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!veiled[i]) continue;
        std::vector<std::size_t> partners;
        brute_judge(points, sensor, c, i, &partners);
        std::sort(partners.begin(), partners.end());
        double gap = INFINITY;
        const float ri = (points[i] - sensor).norm();
        for (std::size_t j : partners) {
            const double g = std::abs((points[j] - sensor).norm() - ri);
            if (!veiled[j] && g < gap) gap = g, out[i] = static_cast<std::int64_t>(j);
        }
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
            // A few tested points: only the rays around them are filed, and each judgement
            // must be the one over every ray.
            std::vector<std::uint8_t> some(points.size(), 0);
            for (auto& t : some) t = u(rng) < 0.05;
            std::vector<std::uint8_t> expected(points.size(), 0);
            for (std::size_t i = 0; i < points.size(); ++i) expected[i] = some[i] && slow[i];
            ASSERT_EQ(veiled_points(points, some, sensor, c, 1 + trial % 2), expected);
            const auto surfaces = veil_surfaces(points, fast, sensor, c, 1 + trial % 2);
            ASSERT_EQ(surfaces, brute_surfaces(points, sensor, c)) << "trial " << trial;
            EXPECT_GT(std::count_if(surfaces.begin(), surfaces.end(),
                                    [](std::int64_t s) { return s >= 0; }),
                      0);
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
    // Each mixed pixel belongs to the surface its range lies nearer to: a plate point when it is
    // nearer the plate than the wall along its ray, else a wall point; nothing else has one.
    const auto surface = veil_surfaces(points, v, sensor, VeilConfig{}, 2);
    std::size_t to_plate = 0, to_wall = 0;
    for (std::size_t k = 0; k < points.size(); ++k) {
        if (kind[k] != 2) {
            EXPECT_EQ(surface[k], -1);
            continue;
        }
        ASSERT_GE(surface[k], 0) << "mixed pixel " << k;
        const Eigen::Vector3f d = points[k].normalized();
        const float r = points[k].norm(), plate = 3.0f / d.x(), wall = 6.0f / d.x();
        const int expected = r - plate < wall - r ? 0 : 1;
        EXPECT_EQ(kind[static_cast<std::size_t>(surface[k])], expected) << "mixed pixel " << k;
        (expected == 0 ? to_plate : to_wall) += 1;
    }
    EXPECT_GT(to_plate, 10u);
    EXPECT_GT(to_wall, 10u);
    // Asked about some points only, it answers for those only, and the same.
    std::vector<std::uint8_t> some(points.size(), 0);
    for (std::size_t k = 0; k < points.size(); k += 3) some[k] = v[k];
    const auto part = veil_surfaces(points, some, sensor, VeilConfig{}, 1);
    for (std::size_t k = 0; k < points.size(); ++k)
        EXPECT_EQ(part[k], some[k] ? surface[k] : -1) << k;
}
