#pragma once
// Ground removal before comparison (the TRADR paper, Section III-B), after Himmelsbach,
// Hundelshausen and Wuensche 2010, "Fast segmentation of 3D point clouds for ground vehicles": the
// plane around the sensor is cut into `segments` azimuth sectors and each sector into range bins of
// `bin_size_m`; each bin's lowest point is its prototype (r, z). Walking outwards, prototypes
// are joined into straight lines z = m r + b by least squares while the line stays flat
// (|m| <= max_slope), fits (RMS error <= max_rmse_m) and the new prototype is within
// max_step_m of the line's prediction; otherwise a new line starts. A sector's ground lines are
// the flat ones connected to the ground under the sensor: the first must start within
// max_start_height_m of the ground height, each next one within max_step_m of the previous
// one's prediction. A point is ground when it lies within max_distance_m of its sector's ground
// line at its range (or the nearest ground line of the sector, up to two bins away). The ground
// height under the sensor is -sensor_height_m, or when that is not set (NaN), the 10th percentile
// of the points' heights relative to the sensor.
//
// Everything is in the reference frame (z up) around the sensor position.
//
// The labels are bit for bit those of the plain implementation (sector by atan2f, prototypes by
// sorting each sector's points, the ground height by std::nth_element), which
// tests/test_ground.cpp keeps as its oracle; ground.cpp gets there with fewer steps.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

namespace mapdiff::occupancy {

struct GroundConfig {
    int segments = 360;               // azimuth sectors (1 deg each)
    double bin_size_m = 0.25;         // range bin length
    double max_slope = 0.15;          // |dz/dr| of a ground line (about 8.5 deg)
    double max_rmse_m = 0.05;         // RMS error of a line's fit
    double max_step_m = 0.15;         // a prototype's or next line's gap to the line, vertically
    double max_start_height_m = 0.3;  // first line's start against the ground height
    double max_distance_m = 0.1;      // point to ground line, vertically, to be ground
    double sensor_height_m = std::numeric_limits<double>::quiet_NaN();  // NaN: estimated
};

// 1 for ground points; non-finite points are 0.
std::vector<std::uint8_t> segment_ground(std::span<const Eigen::Vector3f> points,
                                         const Eigen::Vector3f& sensor,
                                         const GroundConfig& config,
                                         int threads);

namespace detail {
// segment_ground's own steps, for their tests: each point's azimuth sector (-1 where it is not
// finite), and the ground height estimate from heights over the sensor: the value at rank
// size / 10 (non-empty).
std::vector<std::int32_t> ground_sectors(std::span<const Eigen::Vector3f> points,
                                         const Eigen::Vector3f& sensor,
                                         int segments);
float tenth_percentile(std::vector<float> heights);
}  // namespace detail

}  // namespace mapdiff::occupancy
