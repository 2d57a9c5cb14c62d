// pose_at_time (io/trajectory_lookup.hpp) in closed form: exact stamps, interpolation at the
// scan's fraction (translation lerp, rotation slerp), the nearest pose at the ends, and no pose
// beyond the tolerance.

#include <gtest/gtest.h>

#include <cmath>

#include "mapdiff/io/trajectory_lookup.hpp"

using namespace mapdiff;
using namespace mapdiff::io;

namespace {

StampedPose at(double t, double x, double yaw_rad) {
    StampedPose p;
    p.time = t;
    p.pose = Eigen::Translation3d(x, 0, 0) * Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ());
    return p;
}

double yaw(const Eigen::Isometry3d& pose) {
    return std::atan2(pose.linear()(1, 0), pose.linear()(0, 0));
}

}  // namespace

TEST(TrajectoryLookup, ExactInterpolatedNearestAndNone) {
    // Unsorted on purpose: sorted_by_time orders them.
    const std::vector<StampedPose> poses =
        sorted_by_time({at(10.1, 1.0, 0.2), at(10.0, 0.0, 0.0), at(11.0, 5.0, 0.0)});
    PoseLookupConfig cfg;
    cfg.tolerance_s = 0.1;

    auto exact = pose_at_time(poses, 10.1, cfg);
    ASSERT_TRUE(exact.ok());
    EXPECT_DOUBLE_EQ(exact->translation().x(), 1.0);

    // A quarter of the way from 10.0 to 10.1: x = 0.25, yaw = 0.05.
    auto mid = pose_at_time(poses, 10.025, cfg);
    ASSERT_TRUE(mid.ok()) << mid.error().message;
    EXPECT_NEAR(mid->translation().x(), 0.25, 1e-9);
    EXPECT_NEAR(yaw(*mid), 0.05, 1e-9);
    EXPECT_NEAR(mid->linear().determinant(), 1.0, 1e-12);

    // 10.15: the pose after is 0.85 s away, so the one before (0.05 s) is used as it is.
    auto nearest = pose_at_time(poses, 10.15, cfg);
    ASSERT_TRUE(nearest.ok());
    EXPECT_DOUBLE_EQ(nearest->translation().x(), 1.0);
    auto end = pose_at_time(poses, 11.05, cfg);
    ASSERT_TRUE(end.ok());
    EXPECT_DOUBLE_EQ(end->translation().x(), 5.0);

    auto none = pose_at_time(poses, 10.5, cfg);
    ASSERT_FALSE(none.ok());
    EXPECT_NE(none.error().message.find("no pose within 0.1 s (the nearest is 0.4 s away)"),
              std::string::npos)
        << none.error().message;
    EXPECT_FALSE(pose_at_time({}, 0.0, cfg).ok());
    cfg.tolerance_s = -1;
    EXPECT_FALSE(validate(cfg).empty());
}
