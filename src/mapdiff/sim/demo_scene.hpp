#pragma once
// The built-in scene of `mapdiff demo`: a furnished room sampled twice, with one object removed and
// one added between the two epochs, and exact per-point truth in both directions. Surfaces are
// sampled uniformly by area with Gaussian noise (a stand-in for a registered multi-station scan;
// the ray-cast sensor simulator is a separate module).

#include <cstdint>
#include <string>
#include <vector>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff::sim {

struct DemoSceneConfig {
    std::uint32_t seed = 1;
    double points_per_m2 = 600.0;
    double noise_sigma_m = 0.005;
};

struct DemoObject {
    std::string name;
    Eigen::Vector3f box_min, box_max;
    enum class Change { None, Removed, Added } change = Change::None;
};

struct DemoScene {
    PointCloud reference;
    PointCloud scan;
    std::vector<std::uint8_t> reference_truth;  // 1: on the removed object
    std::vector<std::uint8_t> scan_truth;       // 1: on the added object
    std::vector<DemoObject> objects;
};

DemoScene make_demo_scene(const DemoSceneConfig& config = {});

}  // namespace mapdiff::sim
