#pragma once

#include <Eigen/Geometry>
#include <span>
#include <string>

#include "mapdiff/core/expected.hpp"

namespace mapdiff::io {

// A pose given on the command line: seven numbers "x y z qx qy qz qw" (TUM order), or the path
// of a text file holding a 4x4 homogeneous matrix (16 numbers, row-major; e.g. fast_gicp's
// relative.txt) or the seven numbers. The rotation must be orthonormal.
Expected<Eigen::Isometry3d> parse_pose(const std::string& text_or_path);
// The same numbers given as values (the bindings' arrays): 7 (x y z qx qy qz qw), 12 (3x4) or
// 16 (4x4), row-major, checked as parse_pose checks them; errors start with `what`.
Expected<Eigen::Isometry3d> pose_from_values(std::span<const double> values,
                                             const std::string& what);
// x y z and a quaternion (TUM order) that must be unit length within 1e-3 (it is renormalised):
// the one check every pose source with a quaternion makes (--scan-pose, TUM lines, ROS poses).
Expected<Eigen::Isometry3d> pose_from_unit_quaternion(
    double x, double y, double z, double qx, double qy, double qz, double qw);

}  // namespace mapdiff::io
