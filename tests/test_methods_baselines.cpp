// c2c, xor and xor-overlap against brute force and hand-checked grids, and the registry contract.

#include <gtest/gtest.h>

#include <random>

#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/demo_scene.hpp"

using namespace mapdiff;

namespace {

PointCloud cloud_of(std::vector<Eigen::Vector3f> pts) {
    PointCloud c;
    c.points = std::move(pts);
    c.width = static_cast<std::uint32_t>(c.points.size());
    return c;
}

ChangeResult run(const std::string& method,
                 const PointCloud& ref,
                 const PointCloud& scan,
                 const Settings& settings = {}) {
    auto detector = make_detector(method, settings);
    EXPECT_TRUE(detector.ok()) << (detector ? "" : detector.error().message);
    auto result = detect_change(**detector, ref, scan, Eigen::Isometry3d::Identity(), {});
    EXPECT_TRUE(result.ok()) << (result ? "" : result.error().message);
    return std::move(result).value();
}

float brute_distance(const std::vector<Eigen::Vector3f>& pts, const Eigen::Vector3f& q) {
    float best = std::numeric_limits<float>::infinity();
    for (const auto& p : pts) best = std::min(best, (p - q).norm());
    return best;
}

}  // namespace

TEST(C2C, MatchesBruteForceInBothDirections) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(0.0f, 3.0f);
    std::vector<Eigen::Vector3f> a(1500), b(1200);
    for (auto& p : a) p = {u(rng), u(rng), 0.1f * u(rng)};
    for (auto& p : b) p = {u(rng), u(rng), 0.1f * u(rng) + (p.x() > 2.0f ? 0.5f : 0.0f)};
    b.resize(1300, Eigen::Vector3f(10, 10, 10));  // far away: clipped score, changed
    for (const bool exact : {true, false}) {
        const Settings s{{"threshold_m", "0.08"},
                         {"max_distance_m", "0.3"},
                         {"observed_radius_m", "0.3"},
                         {"exact_scores", exact ? "true" : "false"}};
        const ChangeResult r = run("c2c", cloud_of(a), cloud_of(b), s);
        for (std::size_t i = 0; i < b.size(); ++i) {
            const float d = brute_distance(a, b[i]);
            EXPECT_EQ(r.scan_change[i], d > 0.08f) << i;
            if (exact || d > 0.08f) {
                EXPECT_NEAR(r.scan_score[i], std::min(d, 0.3f), 1e-5) << i;
            } else {  // an upper bound from a neighbour in the point's own cell
                EXPECT_GE(r.scan_score[i], d - 1e-6f) << i;
                EXPECT_LE(r.scan_score[i], 0.08f) << i;
            }
        }
        for (std::size_t i = 0; i < a.size(); ++i) {
            const float d = brute_distance(b, a[i]);
            EXPECT_EQ(r.reference_observed[i], d <= 0.3f);
            EXPECT_EQ(r.reference_change[i], d <= 0.3f && d > 0.08f) << i;
        }
    }
}

TEST(C2C, NanPointsStayUnchangedWithNanScore) {
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const ChangeResult r =
        run("c2c", cloud_of({{0, 0, 0}}), cloud_of({{nan, nan, nan}, {0, 0, 0}}));
    EXPECT_EQ(r.scan_change[0], 0);
    EXPECT_TRUE(std::isnan(r.scan_score[0]));
    EXPECT_EQ(r.scan_score[1], 0.0f);
}

TEST(Xor, HandCheckedGrid) {
    // Voxel 1 m. Reference occupies (0,0,0) and (5,0,0); scan occupies (0,0,0), (1,0,0), (3,0,0).
    const PointCloud ref = cloud_of({{0.5f, 0.5f, 0.5f}, {5.5f, 0.5f, 0.5f}});
    const PointCloud scan = cloud_of({{0.2f, 0.2f, 0.2f}, {1.5f, 0.5f, 0.5f}, {3.5f, 0.5f, 0.5f}});
    const Settings s{{"voxel_size_m", "1"}, {"observed_radius_m", "2"}};
    const ChangeResult x = run("xor", ref, scan, s);
    EXPECT_EQ(x.scan_change, (std::vector<std::uint8_t>{0, 1, 1}));
    // (5,0,0) is within 2 m of the scan point at x = 3.5: observed, empty in the scan -> gone.
    EXPECT_EQ(x.reference_change, (std::vector<std::uint8_t>{0, 1}));
    EXPECT_EQ(x.reference_observed, (std::vector<std::uint8_t>{1, 1}));

    const ChangeResult o = run("xor-overlap", ref, scan, s);
    // (1,0,0) neighbours the reference voxel (0,0,0): matched; (3,0,0) has no occupied neighbour.
    EXPECT_EQ(o.scan_change, (std::vector<std::uint8_t>{0, 0, 1}));
    EXPECT_EQ(o.scan_score, (std::vector<float>{0.0f, 0.5f, 1.0f}));
    EXPECT_EQ(o.reference_change, (std::vector<std::uint8_t>{0, 1}));

    // With a 1 m radius the coarse cells [-1, 5) m are observed: the far voxel is not, and so it
    // is never called gone.
    const ChangeResult m =
        run("xor", ref, scan, {{"voxel_size_m", "1"}, {"observed_radius_m", "1"}});
    EXPECT_EQ(m.reference_change, (std::vector<std::uint8_t>{0, 0}));
    EXPECT_EQ(m.reference_observed, (std::vector<std::uint8_t>{1, 0}));
}

TEST(Xor, MinPointsDecidesOccupancy) {
    const PointCloud ref = cloud_of({{0.5f, 0.5f, 0.5f}});
    const PointCloud scan =
        cloud_of({{0.5f, 0.5f, 0.5f}, {2.5f, 0.5f, 0.5f}, {2.6f, 0.5f, 0.5f}, {4.5f, 0.5f, 0.5f}});
    const ChangeResult r = run("xor", ref, scan, {{"voxel_size_m", "1"}, {"min_points", "2"}});
    // The reference voxel has 1 < 2 points: empty. Scan voxel (2,0,0) has 2: new; (4,0,0) has 1.
    EXPECT_EQ(r.scan_change, (std::vector<std::uint8_t>{0, 1, 1, 0}));
}

TEST(Baselines, FindTheDemoSceneChanges) {
    // Dense enough (4000 points/m^2, 2 mm noise) that a 10 cm voxel crossed by a surface is
    // occupied in both epochs; at the demo's 600 points/m^2 XOR's false alarms from sampling
    // alone are several percent, which is the baseline's known weakness, not a bug.
    sim::DemoSceneConfig config;
    config.points_per_m2 = 4000;
    config.noise_sigma_m = 0.002;
    const sim::DemoScene scene = sim::make_demo_scene(config);
    for (const std::string method : {"c2c", "xor", "xor-overlap"}) {
        const ChangeResult r = run(method, scene.reference, scene.scan);
        std::size_t tp = 0, fp = 0, truth = 0;
        for (std::size_t i = 0; i < scene.scan.size(); ++i) {
            tp += r.scan_change[i] && scene.scan_truth[i];
            fp += r.scan_change[i] && !scene.scan_truth[i];
            truth += scene.scan_truth[i];
        }
        // The added 40 cm box (top 0.16 m^2, sides 0.64 m^2): c2c and xor miss the sides' lowest
        // 10 cm, which lie within the threshold of (or in one voxel layer with) the floor:
        // (0.16 + 0.48) / 0.8 = 0.8 of its points. xor-overlap also matches the second layer
        // against the floor: (0.16 + 0.32) / 0.8 = 0.6.
        const double expected_recall = method == "xor-overlap" ? 0.6 : 0.8;
        EXPECT_GT(static_cast<double>(tp) / truth, expected_recall - 0.05) << method;
        EXPECT_LT(static_cast<double>(fp) / scene.scan.size(), 0.01) << method;
        std::size_t gone = 0, gone_truth = 0;
        for (std::size_t i = 0; i < scene.reference.size(); ++i) {
            gone += r.reference_change[i] && scene.reference_truth[i];
            gone_truth += scene.reference_truth[i];
        }
        EXPECT_GT(static_cast<double>(gone) / gone_truth, 0.6) << method;
    }
}

TEST(Registry, RejectsUnknownMethodsKeysAndValues) {
    auto unknown = make_detector("nope", {});
    ASSERT_FALSE(unknown.ok());
    EXPECT_NE(unknown.error().message.find("known: c2c"), std::string::npos);
    auto bad_key = make_detector("c2c", {{"treshold_m", "1"}});
    ASSERT_FALSE(bad_key.ok());
    EXPECT_NE(bad_key.error().message.find("treshold_m"), std::string::npos);
    auto bad_value = make_detector("xor", {{"voxel_size_m", "abc"}});
    ASSERT_FALSE(bad_value.ok());
    EXPECT_NE(bad_value.error().message.find("abc"), std::string::npos);
    auto invalid = make_detector("xor", {{"voxel_size_m", "-1"}});
    ASSERT_FALSE(invalid.ok());
    EXPECT_NE(invalid.error().message.find("> 0"), std::string::npos);
    auto ok = make_detector("c2c", {{"threshold_m", "0.2"}});
    ASSERT_TRUE(ok.ok());
    bool found = false;
    for (const auto& p : (*ok)->parameters()) found |= p.key == "threshold_m" && p.value == "0.2";
    EXPECT_TRUE(found);
}

TEST(Registry, EmptyInputsAreErrorsNotCrashes) {
    auto d = make_detector("c2c", {});
    auto r =
        detect_change(**d, PointCloud{}, cloud_of({{0, 0, 0}}), Eigen::Isometry3d::Identity(), {});
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("reference"), std::string::npos);
}

TEST(Annotate, KeepsEveryPointInOrderWithFields) {
    PointCloud scan = cloud_of({{0, 0, 0}, {5, 5, 5}, {0.01f, 0, 0}});
    scan.add_field("intensity", ScalarType::UInt16).set(1, 42);
    const ChangeResult r = run("c2c", cloud_of({{0, 0, 0}}), scan);
    const PointCloud out = annotate_scan(scan, r);
    ASSERT_EQ(out.size(), 3u);
    EXPECT_EQ(out.points, scan.points);
    EXPECT_EQ(out.field("intensity")->get(1), 42);
    EXPECT_EQ(out.field("change")->get(1), 1);
    EXPECT_EQ(out.field("change")->get(2), 0);
    EXPECT_EQ(out.field("score")->type, ScalarType::Float32);
}

TEST(DetectChange, ScanPoseMovesTheScanIntoTheReference) {
    const PointCloud ref = cloud_of({{10, 0, 0}});
    const PointCloud scan = cloud_of({{0, 0, 0}});
    auto d = make_detector("c2c", {});
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = Eigen::Vector3d(10, 0, 0);
    auto r = detect_change(**d, ref, scan, pose, {});
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->scan_change[0], 0);
}
