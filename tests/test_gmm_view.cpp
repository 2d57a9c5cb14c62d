// gmm-sdp's field-of-view rule (core/view.hpp): points in directions the other cloud's sensor has
// no return in are not judged. Oracles: a brute force over every ray, and a constructed room
// whose reference was scanned with a known blind sector. And the grown veil its fits leave out
// (core/veil.hpp, grown_veil): a brute force, and a wall with a veil whose every point is known.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include "mapdiff/core/veil.hpp"
#include "mapdiff/core/view.hpp"
#include "mapdiff/methods/gmm_sdp.hpp"

namespace {

using namespace mapdiff;

constexpr double kDeg = std::numbers::pi / 180.0;

TEST(SampledDirections, AgreesWithABruteForceOverEveryRay) {
    std::mt19937 rng(7);
    std::normal_distribution<float> n(0, 1);
    std::uniform_real_distribution<float> r(0.5f, 5);
    const Eigen::Vector3f sensor(0.3f, -0.2f, 1.0f);
    // Rays bunched in a cone, so that queries land both near and far from them.
    std::vector<Eigen::Vector3f> points;
    for (int i = 0; i < 3000; ++i) {
        Eigen::Vector3f d(1, 0.3f * n(rng), 0.3f * n(rng));
        points.push_back(sensor + r(rng) * d.normalized());
    }
    points.push_back(Eigen::Vector3f::Constant(std::nanf("")));
    points.push_back(sensor);  // no ray
    const double angle_deg = 1.0;
    const SampledDirections seen(points, sensor, angle_deg);
    const double cos_angle = std::cos(angle_deg * kDeg);
    int sampled = 0, tested = 0;
    for (int q = 0; q < 4000; ++q) {
        Eigen::Vector3f d(1, 0.5f * n(rng), 0.5f * n(rng));
        const Eigen::Vector3f x = sensor + r(rng) * d.normalized();
        const Eigen::Vector3f u = (x - sensor).normalized();
        double best = -1;
        for (const Eigen::Vector3f& p : points)
            if (p.allFinite() && (p - sensor).norm() > 0)
                best = std::max(best, static_cast<double>(u.dot((p - sensor).normalized())));
        if (std::abs(best - cos_angle) < 1e-6) continue;  // a tie in float: either answer
        ++tested;
        sampled += best >= cos_angle;
        EXPECT_EQ(seen.sampled(x), best >= cos_angle) << "query " << q;
    }
    EXPECT_GT(sampled, 400);
    EXPECT_LT(sampled, tested - 400);
    EXPECT_FALSE(seen.sampled(sensor));
    EXPECT_FALSE(seen.sampled(Eigen::Vector3f::Constant(std::nanf(""))));
}

// A round room (radius 3 m) seen from its centre by rays every 0.75 deg, 18 deg up and down.
// The reference's scanner has a blind sector behind it (azimuth beyond +-135 deg, as a
// UTM-30LX's 270 deg); the scan sees all round, and a new plate 2.6 m ahead (azimuth 0) hides
// the wall behind it.
struct Room {
    PointCloud reference, scan;
    std::vector<std::uint8_t> blind;  // scan points more than 1 deg inside the blind sector
    std::vector<std::uint8_t> plate;  // scan points on the plate
};

Room room() {
    Room r;
    const auto pose = Eigen::Isometry3d::Identity();
    r.reference.sensor_pose = pose;
    r.scan.sensor_pose = pose;
    for (double az = -180; az < 180; az += 0.75)
        for (double el = -18; el <= 18; el += 0.75) {
            const Eigen::Vector3d u(std::cos(el * kDeg) * std::cos(az * kDeg),
                                    std::cos(el * kDeg) * std::sin(az * kDeg), std::sin(el * kDeg));
            const double wall = 3.0 / std::cos(el * kDeg);
            const bool on_plate = std::abs(az) < 7 && std::abs(el) < 7;
            const double range = on_plate ? 2.6 / u.x() : wall;
            if (std::abs(az) <= 135) r.reference.points.push_back((wall * u).cast<float>());
            r.scan.points.push_back((range * u).cast<float>());
            r.blind.push_back(std::abs(az) > 136);
            r.plate.push_back(on_plate);
        }
    r.reference.width = static_cast<std::uint32_t>(r.reference.points.size());
    r.scan.width = static_cast<std::uint32_t>(r.scan.points.size());
    return r;
}

std::size_t count_where(std::span<const std::uint8_t> flags, std::span<const std::uint8_t> mask) {
    std::size_t n = 0;
    for (std::size_t i = 0; i < flags.size(); ++i) n += flags[i] && mask[i];
    return n;
}

const std::uint8_t* field_of(const ChangeResult& r, std::string_view name) {
    for (const Field& f : r.scan_fields)
        if (f.name == name) return f.as<std::uint8_t>().data();
    return nullptr;
}

TEST(GmmSdpFieldOfView, ScanPointsTheReferenceNeverLookedAtAreNotNew) {
    const Room room_ = room();
    gmm_sdp::Config config;
    config.removed = false;
    config.veil_filter = false;  // the room has no mixed pixels; this isolates the rule
    auto model = gmm_sdp::build(room_.reference, config, {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    gmm_sdp::Config off = config;
    off.field_of_view = false;
    auto without = gmm_sdp::detect(*model, room_.scan, off, {});
    auto with = gmm_sdp::detect(*model, room_.scan, config, {});
    ASSERT_TRUE(without.ok() && with.ok());
    const std::size_t blind = count_where(room_.blind, room_.blind);
    const std::size_t plate = count_where(room_.plate, room_.plate);
    // Without the rule the wall behind the scanner is new (nothing in the mixture is near it).
    EXPECT_GT(count_where(without->scan_change, room_.blind), blind * 9 / 10);
    EXPECT_EQ(field_of(*without, "unseen"), nullptr);
    // With it none of that is, and each point it unflags is marked unseen.
    EXPECT_EQ(count_where(with->scan_change, room_.blind), 0u);
    const std::uint8_t* unseen = field_of(*with, "unseen");
    ASSERT_NE(unseen, nullptr);
    for (std::size_t i = 0; i < room_.scan.size(); ++i) {
        if (room_.blind[i]) {
            EXPECT_EQ(unseen[i], without->scan_change[i]) << i;
        }
        if (room_.plate[i]) {
            EXPECT_EQ(unseen[i], 0) << i;  // in view: the plate is judged
        }
        if (unseen[i]) {
            EXPECT_EQ(with->scan_change[i], 0) << i;
        }
    }
    // The new plate, in view, is found as before: every point of it.
    EXPECT_EQ(count_where(with->scan_change, room_.plate), plate);
    EXPECT_EQ(count_where(without->scan_change, room_.plate), plate);
    // Elsewhere in view nothing changes.
    std::vector<std::uint8_t> in_view(room_.scan.size());
    for (std::size_t i = 0; i < in_view.size(); ++i) in_view[i] = !room_.blind[i] && !unseen[i];
    for (std::size_t i = 0; i < in_view.size(); ++i) {
        if (in_view[i]) {
            EXPECT_EQ(with->scan_change[i], without->scan_change[i]) << i;
        }
    }
    // A reference without a known sensor has no view: the rule stays off.
    PointCloud merged = room_.reference;
    merged.sensor_pose.reset();
    auto unknown = gmm_sdp::build(merged, config, {});
    ASSERT_TRUE(unknown.ok());
    EXPECT_EQ(unknown->reference_view, nullptr);
    auto r = gmm_sdp::detect(*unknown, room_.scan, config, {});
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->scan_change, without->scan_change);
}

// Roles swapped: the all-round cloud (with the plate) as the reference, the blind one as the scan.
// The plate is gone; the wall behind the blind scanner was not observed, so it is not gone.
TEST(GmmSdpFieldOfView, ReferencePointsTheScanNeverLookedAtAreNotObserved) {
    const Room room_ = room();
    gmm_sdp::Config config;
    config.veil_filter = false;
    auto model = gmm_sdp::build(room_.scan, config, {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    gmm_sdp::Config off = config;
    off.field_of_view = false;
    auto with = gmm_sdp::detect(*model, room_.reference, config, {});
    auto without = gmm_sdp::detect(*model, room_.reference, off, {});
    ASSERT_TRUE(with.ok() && without.ok());
    // Within observed_radius_m (0.5 m) of the blind cloud's last rays the wall counts as
    // observed without the rule, and is gone there.
    EXPECT_GT(count_where(without->reference_observed, room_.blind), 0u);
    EXPECT_GT(count_where(without->reference_change, room_.blind), 0u);
    EXPECT_EQ(count_where(with->reference_observed, room_.blind), 0u);
    EXPECT_EQ(count_where(with->reference_change, room_.blind), 0u);
    const std::size_t plate = count_where(room_.plate, room_.plate);
    EXPECT_EQ(count_where(with->reference_change, room_.plate), plate);
    EXPECT_EQ(count_where(with->reference_observed, room_.plate), plate);
}

TEST(GrownVeil, AgreesWithABruteForceOverTheNearestPoints) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0, 1);
    std::vector<Eigen::Vector3f> points(2000);
    std::vector<std::uint8_t> veiled(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
        // Veiled points bunched in one corner, so that both verdicts occur.
        points[i] = Eigen::Vector3f(u(rng), u(rng), u(rng));
        veiled[i] = u(rng) < 0.8f * (1 - points[i].x());
    }
    points[5] = Eigen::Vector3f::Constant(std::nanf(""));
    const int k = 8;
    const auto grown = grown_veil(points, veiled, k, 2);
    ASSERT_EQ(grown.size(), points.size());
    int added = 0;
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (veiled[i]) {
            EXPECT_EQ(grown[i], 1);
            continue;
        }
        if (!points[i].allFinite()) {
            EXPECT_EQ(grown[i], 0);
            continue;
        }
        std::vector<std::pair<float, std::size_t>> by_distance;
        for (std::size_t j = 0; j < points.size(); ++j)
            if (j != i && points[j].allFinite())
                by_distance.emplace_back((points[j] - points[i]).squaredNorm(), j);
        std::partial_sort(by_distance.begin(), by_distance.begin() + k, by_distance.end());
        int in_veil = 0;
        for (int n = 0; n < k; ++n) in_veil += veiled[by_distance[n].second];
        EXPECT_EQ(grown[i], 2 * in_veil > k ? 1 : 0) << i;
        added += grown[i];
    }
    EXPECT_GT(added, 50);
    EXPECT_EQ(grown_veil(points, std::vector<std::uint8_t>(points.size(), 0), k, 1),
              std::vector<std::uint8_t>(points.size(), 0));
}

// A wall (x = 3, 2 cm grid) and, behind a plate's edge, a veil: a sheet of points along the rays
// from the sensor at the origin through the edge (y = 0, z in [0, 1]), ranges from 1.5 to 2.9 m.
// The filter flagged the veil but every fifth of its points; grown, it covers all of them and
// no wall point.
TEST(GrownVeil, CoversAVeilsMissedPointsAndNoSurface) {
    std::vector<Eigen::Vector3f> points;
    std::vector<std::uint8_t> veiled, is_veil;
    for (float y = -1; y <= 1.001f; y += 0.02f)
        for (float z = 0; z <= 1.001f; z += 0.02f) {
            points.emplace_back(3.0f, y, z);
            veiled.push_back(0);
            is_veil.push_back(0);
        }
    int n = 0;
    for (float z = 0.01f; z <= 1.0f; z += 0.02f)
        for (float r = 1.5f; r <= 2.9f; r += 0.02f, ++n) {
            points.push_back(r / 1.5f * Eigen::Vector3f(1.5f, 0.0f, z * 1.5f / 3.0f));
            veiled.push_back(n % 5 != 0);
            is_veil.push_back(1);
        }
    const auto grown = grown_veil(points, veiled, 8, 1);
    EXPECT_EQ(grown, is_veil);
}

}  // namespace
