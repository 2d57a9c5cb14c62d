#pragma once
// Alignment options shared by `mapdiff align` and `detect --align`: --set key=value through
// AlignConfig's parameter table (mapdiff/align/params.hpp), and the alignment as JSON.

#include <nlohmann/json.hpp>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::cli {

// Settings applied over the defaults; an unknown key or bad value throws Failure.
align::AlignConfig align_config(const Settings& settings);
// What the aligners align to: the reference without an OctoMap's free leaves (`occupied` 0),
// which load_reference keeps for the methods that use free space.
PointCloud alignment_target(const PointCloud& reference);
// [x, y, z, qx, qy, qz, qw], as --scan-pose takes it.
nlohmann::json pose_xyz_quat(const Eigen::Isometry3d& pose);
nlohmann::json alignment_json(const align::AlignResult& r, align::Method method);
// Empty when the pose may be used: converged, or degenerate (but otherwise converged) with
// allow_degenerate, or anything with allow_unconverged. Otherwise the one-line reason, ending in
// which flag would `what` (e.g. "detect anyway").
std::string alignment_refusal(const align::AlignResult& r,
                              bool allow_unconverged,
                              bool allow_degenerate,
                              const std::string& what);

}  // namespace mapdiff::cli
