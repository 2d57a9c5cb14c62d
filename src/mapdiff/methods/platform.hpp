#pragma once
// The scanner's own platform, for the methods that have no notion of a sensor (c2c, xor,
// xor-overlap, m3c2, ndt-sdp, ndt-l2, ndt-class): returns closer than min_range_m to their own
// cloud's sensor are the robot, the tripod or the operator, not the scene. In the other cloud's
// frame they stand where that cloud saw free space, so a method that compares points alone
// reports them new on one side and gone on the other (pcl-room: 20 % of each scan,
// docs/real-data.md). They are left out of the model and of the comparison (made NaN, which every
// method skips), and reported as no change, in place: outputs keep every input point. Points at
// the sensor itself are never the scene, whatever min_range_m.
// gmm-sdp and occupancy take the same two settings in their own configs, where they also shape
// the fit and the ray casting.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff {

struct PlatformCrop {
    double min_range_m = 0.0;      // 0: only the points at the sensor (no return)
    std::string reference_origin;  // "x y z" (world, m): where a one-scan reference was taken
};

const std::vector<Param<PlatformCrop>>& platform_crop_params();
std::string validate(const PlatformCrop& crop);

// Where a reference that is one scan was taken, in its coordinates (reference_origin, else
// the cloud's sensor pose); none for a merged map.
std::optional<Eigen::Vector3f> reference_sensor(const PointCloud& reference,
                                                const std::string& reference_origin);

// 1 on each point within min_range_m of `sensor`, and always on those at it (within 1 mm: a
// driver's 0 0 0 for a beam with no return); empty without a sensor or when no point is that
// close.
std::vector<std::uint8_t> platform_points(const std::vector<Eigen::Vector3f>& points,
                                          const std::optional<Eigen::Vector3f>& sensor,
                                          double min_range_m);

// One cloud's platform: its sensor, where known, and platform_points' flags (empty: none).
struct Platform {
    std::optional<Eigen::Vector3f> sensor;
    std::vector<std::uint8_t> points;
};
// The reference's (its sensor from reference_sensor) and a scan's (from its sensor pose).
Platform reference_platform(const PointCloud& reference, const PlatformCrop& crop);
Platform scan_platform(const PointCloud& scan, const PlatformCrop& crop);

// `cloud` with its flagged points made NaN (fields, poses and origin kept).
PointCloud without_platform(const PointCloud& cloud, const std::vector<std::uint8_t>& flagged);

// Platform entries of each side become "no change": change 0, score 0, and on the reference side
// not observed. The scan side is `scan.points`, or, when the result reports at other points
// (m3c2's cores, result.output_points), those within min_range_m of either sensor. The reference
// side is `reference.points`, or, when the result reports voxel centres (result.reference_points),
// those within min_range_m of the reference's sensor.
void clear_platform(ChangeResult& result,
                    const Platform& scan,
                    const Platform& reference,
                    double min_range_m);

}  // namespace mapdiff
