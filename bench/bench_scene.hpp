#pragma once
// Synthetic benchmark clouds: the demo room (planes and boxes sampled by area with 5 mm noise, one
// box removed, one added) with the sampling density raised until each epoch has about `points`
// points. Surfaces, not uniform 3D noise, so voxel occupancy and neighbour counts look like a
// real indoor scan.

#include <cmath>
#include <cstddef>
#include <map>

#include "mapdiff/sim/demo_scene.hpp"

namespace mapdiff::bench {

// The demo room at 600 points/m2 holds about this many reference points.
inline double demo_density_for(std::size_t points) {
    static const double base = [] {
        sim::DemoSceneConfig c;
        return static_cast<double>(sim::make_demo_scene(c).reference.size()) / c.points_per_m2;
    }();
    return static_cast<double>(points) / base;
}

inline sim::DemoScene make_scene(std::size_t points, std::uint32_t seed = 1) {
    sim::DemoSceneConfig config;
    config.seed = seed;
    config.points_per_m2 = demo_density_for(points);
    return sim::make_demo_scene(config);
}

// One scene per size, built on first use (generating 1M points takes longer than most cases).
inline const sim::DemoScene& cached_scene(std::size_t points) {
    static std::map<std::size_t, sim::DemoScene> scenes;
    auto it = scenes.find(points);
    if (it == scenes.end()) it = scenes.emplace(points, make_scene(points)).first;
    return it->second;
}

}  // namespace mapdiff::bench
