// min_range_m for the methods without a sensor model (methods/platform.hpp): each cloud's
// returns near its own sensor are left out and reported unchanged, in place, and nothing else
// moves. The scene's truth is known: two floors that agree, and a platform block under each
// sensor, which the other cloud never saw.

#include <gtest/gtest.h>

#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/registry.hpp"

using namespace mapdiff;

namespace {

const Eigen::Vector3f kReferenceSensor(0, 0, 1);
const Eigen::Vector3f kScanSensor(3, 2, 1);

// A 6 x 6 m floor at z = 0 sampled every 0.1 m (offset by `shift`), and a 0.2 m block of points
// 0.1 to 0.3 m under `sensor`.
std::vector<Eigen::Vector3f> floor_and_platform(float shift, const Eigen::Vector3f& sensor) {
    std::vector<Eigen::Vector3f> p;
    for (int i = 0; i < 60; ++i)
        for (int j = 0; j < 60; ++j) p.emplace_back(-1.5f + 0.1f * i + shift, -2 + 0.1f * j, 0);
    for (int i = 0; i < 5; ++i)
        for (int j = 0; j < 5; ++j)
            for (int k = 0; k < 5; ++k)
                p.push_back(sensor + Eigen::Vector3f(-0.1f + 0.05f * i, -0.1f + 0.05f * j,
                                                     -0.3f + 0.05f * k));
    return p;
}

PointCloud cloud_of(std::vector<Eigen::Vector3f> pts) {
    PointCloud c;
    c.points = std::move(pts);
    c.width = static_cast<std::uint32_t>(c.points.size());
    return c;
}

// The scan in the reference frame with its sensor pose, as `detect --scan-pose` gives it.
PointCloud scan_cloud() {
    PointCloud s = cloud_of(floor_and_platform(0.05f, kScanSensor));
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = kScanSensor.cast<double>();
    s.sensor_pose = pose;
    return s;
}

bool near(const Eigen::Vector3f& p, const Eigen::Vector3f& sensor) {
    return (p - sensor).norm() < 0.5f;
}

// Within 1 m of the sensor across the floor: the floor under either block shares m3c2's
// vertical cylinders with it.
bool under(const Eigen::Vector3f& p, const Eigen::Vector3f& sensor) {
    return (p - sensor).head<2>().norm() < 1.0f;
}

ChangeResult run(const std::string& method, Settings settings) {
    if (method == "m3c2")  // fixed radii: the automatic ones follow the point spacing
        settings.insert(settings.begin(),
                        {{"normal_radius_m", "0.3"}, {"cylinder_radius_m", "0.3"}});
    auto detector = make_detector(method, settings);
    EXPECT_TRUE(detector.ok()) << (detector ? "" : detector.error().message);
    auto result = detect_change(**detector, cloud_of(floor_and_platform(0, kReferenceSensor)),
                                scan_cloud(), Eigen::Isometry3d::Identity(), {});
    EXPECT_TRUE(result.ok()) << (result ? "" : result.error().message);
    return std::move(result).value();
}

const std::vector<std::string> kMethods{"c2c",     "xor",    "xor-overlap", "m3c2",
                                        "ndt-sdp", "ndt-l2", "ndt-class"};
const Settings kCrop{{"min_range_m", "0.5"}, {"reference_origin", "0 0 1"}};

}  // namespace

TEST(Platform, EachPointMethodLeavesBothPlatformsOutAndChangesNothingElse) {
    const PointCloud scan = scan_cloud();
    const std::vector<Eigen::Vector3f> reference = floor_and_platform(0, kReferenceSensor);
    for (const std::string& method : kMethods) {
        SCOPED_TRACE(method);
        const ChangeResult off = run(method, {});
        const ChangeResult on = run(method, kCrop);
        ASSERT_EQ(on.scan_change.size(), scan.size());
        std::size_t platform_flagged_off = 0;
        for (std::size_t i = 0; i < scan.size(); ++i) {
            if (near(scan.points[i], kScanSensor)) {
                EXPECT_EQ(on.scan_change[i], 0) << i;
                EXPECT_EQ(on.scan_score[i], 0.0f) << i;
                platform_flagged_off += off.scan_change[i];
            } else if (!under(scan.points[i], kScanSensor) &&
                       !under(scan.points[i], kReferenceSensor)) {  // judged as before
                EXPECT_EQ(on.scan_change[i], off.scan_change[i]) << i;
            }
        }
        // The scene has the fault the setting is for. m3c2 finds no reference point in the
        // block's cylinders, so it flags the floor under the block instead (the block's points
        // share that floor's cylinders).
        if (method != "m3c2") {
            EXPECT_GT(platform_flagged_off, 100u);
        }
        std::size_t under_off = 0, under_on = 0;
        for (std::size_t i = 0; i < scan.size(); ++i)
            if (under(scan.points[i], kScanSensor) && !near(scan.points[i], kScanSensor)) {
                under_off += off.scan_change[i];
                under_on += on.scan_change[i];
            }
        EXPECT_LE(under_on, under_off);
        if (method == "m3c2") {
            EXPECT_GT(under_off, under_on);
        }
        if (on.reference_change.empty()) continue;  // m3c2: no reference side
        ASSERT_EQ(on.reference_change.size(), reference.size());
        for (std::size_t j = 0; j < reference.size(); ++j)
            if (near(reference[j], kReferenceSensor)) {
                EXPECT_EQ(on.reference_change[j], 0) << j;
                EXPECT_EQ(on.reference_observed[j], 0) << j;
            } else {
                EXPECT_EQ(on.reference_change[j], off.reference_change[j]) << j;
            }
    }
}

TEST(Platform, IsListedAndCheckedForEachPointMethod) {
    for (const std::string& method : kMethods) {
        bool listed = false;
        for (const ParamInfo& p : find_method(method)->defaults) listed |= p.key == "min_range_m";
        EXPECT_TRUE(listed) << method;
        auto bad = make_detector(method, {{"min_range_m", "-1"}});
        ASSERT_FALSE(bad.ok()) << method;
        EXPECT_NE(bad.error().message.find("min_range_m must be >= 0"), std::string::npos);
        auto unknown = make_detector(method, {{"min_range", "1"}});
        ASSERT_FALSE(unknown.ok()) << method;
        EXPECT_NE(unknown.error().message.find("min_range_m, reference_origin)"), std::string::npos)
            << unknown.error().message;
        auto two = make_detector(method, {{"reference_origin", "1 2"}});
        ASSERT_FALSE(two.ok()) << method;
        EXPECT_NE(two.error().message.find("reference_origin"), std::string::npos);
    }
    // Without a reference sensor only the scan's platform can be told.
    auto detector = make_detector("c2c", {{"min_range_m", "0.5"}});
    ASSERT_TRUE(detector.ok());
    auto r = detect_change(**detector, cloud_of(floor_and_platform(0, kReferenceSensor)),
                           scan_cloud(), Eigen::Isometry3d::Identity(), {});
    ASSERT_TRUE(r.ok());
    const std::vector<Eigen::Vector3f> reference = floor_and_platform(0, kReferenceSensor);
    std::size_t reference_platform_gone = 0;
    for (std::size_t j = 0; j < reference.size(); ++j)
        if (near(reference[j], kReferenceSensor)) reference_platform_gone += r->reference_change[j];
    EXPECT_GT(reference_platform_gone, 0u);
}

TEST(Platform, NdtClassVotingLeavesItOutOfTheVotes) {
    for (const bool crop : {false, true}) {
        Settings s{{"voting", "true"}};
        if (crop) s.insert(s.end(), kCrop.begin(), kCrop.end());
        auto detector = make_detector("ndt-class", s);
        ASSERT_TRUE(detector.ok());
        OnlineDetector online(**detector);
        ASSERT_TRUE(online.voting());
        ASSERT_TRUE(online.build(cloud_of(floor_and_platform(0, kReferenceSensor)), {}).ok());
        const PointCloud scan = scan_cloud();
        auto r = online.detect(scan, {});
        ASSERT_TRUE(r.ok());
        std::size_t flagged = 0;
        for (std::size_t i = 0; i < scan.size(); ++i)
            if (near(scan.points[i], kScanSensor)) flagged += r->scan_change[i];
        float votes_at_platform = 0;
        const ndt_class::VoteGrid& votes = *online.votes();
        for (std::size_t v = 0; v < votes.appeared.size(); ++v)
            if (near(voxel_center(votes.appeared.keys()[v],
                                  static_cast<float>(votes.appeared.voxel_size_m())),
                     kScanSensor))
                votes_at_platform += votes.appeared.cells()[v];
        if (crop) {
            EXPECT_EQ(flagged, 0u);
            EXPECT_EQ(votes_at_platform, 0.0f);
        } else {
            EXPECT_GT(votes_at_platform, 0.0f);
        }
    }
}

// A driver's 0 0 0 (a beam with no return) lies at its sensor: never the scene, even with the
// default min_range_m of 0, in every method, and the other points are judged as without them.
TEST(Platform, PointsAtTheSensorAreNoReturnsByDefault) {
    PointCloud scan = scan_cloud();
    const std::size_t n = scan.size();
    PointCloud with_zeros = scan;
    with_zeros.points.insert(with_zeros.points.end(), 50, kScanSensor);
    with_zeros.width = static_cast<std::uint32_t>(with_zeros.points.size());
    const PointCloud reference = cloud_of(floor_and_platform(0, kReferenceSensor));
    for (const std::string& method : kMethods) {
        SCOPED_TRACE(method);
        Settings s;
        if (method == "m3c2") s = {{"normal_radius_m", "0.3"}, {"cylinder_radius_m", "0.3"}};
        auto detector = make_detector(method, s);
        ASSERT_TRUE(detector.ok());
        auto plain = detect_change(**detector, reference, scan, Eigen::Isometry3d::Identity(), {});
        auto zeros =
            detect_change(**detector, reference, with_zeros, Eigen::Isometry3d::Identity(), {});
        ASSERT_TRUE(plain.ok() && zeros.ok());
        for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(zeros->scan_change[i], plain->scan_change[i]);
        for (std::size_t i = n; i < with_zeros.size(); ++i) EXPECT_EQ(zeros->scan_change[i], 0);
    }
}
