#pragma once
// Reading trajectories: one pose per scan of a sequence (`mapdiff sequence --poses`).

#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff::io {

struct StampedPose {
    double time = 0;  // seconds (TUM); the line index for KITTI, which has no stamps
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // sensor -> world
};

enum class TrajectoryFormat { Tum, Kitti };

// TUM: "t x y z qx qy qz qw" per line. KITTI odometry: 12 numbers per line, the 3x4 matrix
// [R | t] row-major. Blank lines and lines starting with '#' are skipped; the format is taken
// from the column count of the first pose line and every later line must have the same.
// Quaternions must be unit length within 1e-3 (they are renormalised), rotation blocks
// orthonormal within 1e-4. Errors read "FILE:LINE: problem". `name` is used in messages.
Expected<std::vector<StampedPose>> parse_trajectory(std::string_view text, const std::string& name);
Expected<std::vector<StampedPose>> read_trajectory(const std::filesystem::path& path);

}  // namespace mapdiff::io
