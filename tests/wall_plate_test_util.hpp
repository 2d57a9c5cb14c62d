#pragma once
// Shared by test_occupancy_beams.cpp and test_presence.cpp: a 2 m x 2 m wall at x = 3 m, every
// 2 cm, seen from the origin, and the same scene with a plate at x = 2 m hiding part of it
// (y and z 0.3 to 0.6 m there: the beams it covers end on it, at 2/3 of their way). Both clouds
// list one point per beam in the same order, with their sensor at the origin.

#include <Eigen/Geometry>
#include <cstdint>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff::test {

struct WallAndPlate {
    PointCloud with_plate, without;
};

inline bool in_plate(float y, float z) {
    return y >= 0.3f && y <= 0.6f && z >= 0.3f && z <= 0.6f;
}

inline WallAndPlate wall_and_plate() {
    WallAndPlate s;
    for (float y = -1.0f; y <= 1.0f; y += 0.02f)
        for (float z = -1.0f; z <= 1.0f; z += 0.02f) {
            const Eigen::Vector3f wall(3.0f, y, z), on_plate = wall * (2.0f / 3.0f);
            s.without.points.push_back(wall);
            s.with_plate.points.push_back(in_plate(on_plate.y(), on_plate.z()) ? on_plate : wall);
        }
    for (PointCloud* c : {&s.with_plate, &s.without}) {
        c->width = static_cast<std::uint32_t>(c->size());
        c->sensor_pose = Eigen::Isometry3d::Identity();
    }
    return s;
}

}  // namespace mapdiff::test
