#pragma once
// The pose of a scan from a trajectory by time stamp, for scans and poses recorded on their own
// clocks (a ROS bag's cloud and pose topics, or a TUM file beside a bag).
//
// Rule: a pose stamped within `exact_s` of the scan is used as it is. Otherwise, when the poses
// just before and just after the scan both lie within `tolerance_s` of it, the pose is
// interpolated between them (translation linearly, rotation by slerp, both at the scan's
// fraction of the interval). Otherwise the nearer of the two is used when it lies within
// `tolerance_s` (a scan at either end of the trajectory). Otherwise there is no pose.

#include <Eigen/Geometry>
#include <span>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/io/trajectory_io.hpp"

namespace mapdiff::io {

struct PoseLookupConfig {
    double tolerance_s = 0.05;  // the farthest a pose's stamp may be from the scan's
    double exact_s = 1e-6;      // stamps this close are the same instant (no interpolation)
};

// "" when valid, else one line naming the parameter.
std::string validate(const PoseLookupConfig& config);

// The trajectory sorted by time (stable: equal stamps keep their order).
std::vector<StampedPose> sorted_by_time(std::vector<StampedPose> poses);

// The pose at time `t` by the rule above from a trajectory sorted by time. The error says how
// far the nearest pose is.
Expected<Eigen::Isometry3d> pose_at_time(std::span<const StampedPose> sorted,
                                         double t,
                                         const PoseLookupConfig& config);

// Translation lerp and rotation slerp from a (f = 0) to b (f = 1).
Eigen::Isometry3d interpolate(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double f);

}  // namespace mapdiff::io
