#pragma once
// Scenarios: a scene in two epochs (reference and current), the sensors that observed each, and
// the exact truth. `simulate_scenario` maps the reference epoch with one sensor (e.g. TLS
// stations, merged into one world-frame cloud) and records scans of the current epoch with
// another, each with its true pose and the pose a localiser would have estimated.
//
// Truth fields, on every cloud: `object_id` (int32; 0 static structure, > 0 an object, -1 no
// return) and `change` (uint8): on the reference, 1 on points of objects that were removed or
// moved away; on scans, 1 on points of objects that appeared or moved there. Scenarios with
// ground surfaces (plant, street) add `ground` (uint8): 1 on floor, road, sidewalk, grating and
// stair-tread returns seen from above.

#include <Eigen/Geometry>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "mapdiff/core/context.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"
#include "mapdiff/sim/scene.hpp"

namespace mapdiff::sim {

enum class ChangeKind { Appeared, Removed, Moved };
std::string_view change_kind_name(ChangeKind kind);  // "appeared", "removed", "moved"

struct ObjectTruth {
    std::int32_t id = 0;
    std::string name;   // e.g. "cube 20 cm"
    std::string shape;  // box, cube, cylinder, person, car, ...
    ChangeKind kind = ChangeKind::Appeared;
    Box3 reference_box;  // world frame, where it was (invalid when it appeared)
    Box3 current_box;    // where it is now (invalid when it was removed)
    Eigen::Vector3f size_m = Eigen::Vector3f::Zero();  // its own dimensions
    std::vector<int> scans;  // the scans of the current epoch it is present in
};

struct SimulatedScan {
    PointCloud cloud;                  // sensor frame, fields object_id and change
    Eigen::Isometry3d true_pose;       // sensor -> world
    Eigen::Isometry3d estimated_pose;  // with localisation error and drift
    double time_s = 0.0;
};

struct Simulation {
    std::string scenario;
    std::uint64_t seed = 0;
    std::vector<std::pair<std::string, std::string>> parameters;  // every key with its value used
    std::string reference_sensor, scan_sensor;
    std::vector<Eigen::Isometry3d> stations;  // reference sensor poses (true: the map is exact)
    std::vector<double> station_times_s;      // one per station
    // One scan per station in its sensor frame, with the same fields as `reference`; the merged
    // reference is exactly their concatenation, each moved by its station pose, in order.
    std::vector<PointCloud> reference_scans;
    PointCloud reference;  // world frame, fields object_id and change
    std::vector<SimulatedScan> scans;
    std::vector<ObjectTruth> objects;
};

// key=value overrides, in order; later ones win.
using ScenarioSettings = std::vector<std::pair<std::string, std::string>>;

struct ScenarioInfo {
    std::string name, summary;
    std::vector<std::pair<std::string, std::string>> defaults;  // key, default value
    std::vector<std::string> help;                              // "unit: what", per key
};
const std::vector<ScenarioInfo>& scenarios();  // hall, road, office, plant, street

// Unknown scenario or parameter, or a malformed value: an error naming it.
Expected<Simulation> simulate_scenario(std::string_view name,
                                       std::uint64_t seed,
                                       const ScenarioSettings& settings,
                                       const RunContext& ctx);

// Per-voxel truth at any voxel size: a voxel is changed when any changed point lies in it.
// Keys are of world coordinates (origin + point); NaN points are skipped.
struct VoxelTruth {
    std::uint32_t points = 0;
    std::uint32_t changed_points = 0;
    bool changed() const { return changed_points > 0; }
};
VoxelMap<VoxelTruth> truth_voxels(const PointCloud& cloud,
                                  std::span<const std::uint8_t> change,
                                  double voxel_size_m);

// The reference scans in the merged reference's frame and origin, each with its station as
// sensor_pose: what Detector::build_from_scans takes (methods that cast every scan's beams).
std::vector<PointCloud> station_scans(const Simulation& s);

// The `change` field of a cloud as bytes (empty when it has none).
std::vector<std::uint8_t> change_labels(const PointCloud& cloud);

}  // namespace mapdiff::sim
