#pragma once

#include <Eigen/Geometry>
#include <string>

#include "mapdiff/core/expected.hpp"

namespace mapdiff::io {

// A pose given on the command line: seven numbers "x y z qx qy qz qw" (TUM order), or the path
// of a text file holding a 4x4 homogeneous matrix (16 numbers, row-major; e.g. fast_gicp's
// relative.txt) or the seven numbers. The rotation must be orthonormal.
Expected<Eigen::Isometry3d> parse_pose(const std::string& text_or_path);

}  // namespace mapdiff::io
