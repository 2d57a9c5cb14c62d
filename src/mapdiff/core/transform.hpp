#pragma once

#include <Eigen/Geometry>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

// Pose from a translation and a unit quaternion (x y z qx qy qz qw, the TUM order).
Eigen::Isometry3d pose_from_xyz_quat(
    double x, double y, double z, double qx, double qy, double qz, double qw);

// The cloud's points moved by `pose` (applied to world coordinates) and re-expressed relative to
// `new_origin`, all in double precision so that UTM-size coordinates keep their millimetres.
// Fields, order, organized shape and NaN points are kept; the sensor pose moves with the points.
PointCloud transform_to_origin(const PointCloud& cloud,
                               const Eigen::Isometry3d& pose,
                               const Eigen::Vector3d& new_origin);

// transform_to_origin with the cloud's own origin.
inline PointCloud transformed(const PointCloud& cloud, const Eigen::Isometry3d& pose) {
    return transform_to_origin(cloud, pose, cloud.origin);
}

// All clouds in one, expressed relative to the first's origin, in order. Fields present in every
// cloud with the same type are kept; others are dropped (the caller is told which by `dropped`).
PointCloud concatenate(std::span<const PointCloud> clouds, std::vector<std::string>* dropped);

}  // namespace mapdiff
