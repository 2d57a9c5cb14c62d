#pragma once
// Veiling (mixed-pixel) points: a laser beam that straddles the edge of a near surface and the
// surface behind it returns a range in between (Hebert and Krotkov 1992; Tuley, Vandapel and
// Hebert 2005 call these "veil" points), a point floating in free space. Change detection takes
// them for new objects, and in a reference map they fill free space: on the simulated plant
// (UTM-30LX, mixed pixels at 20 % of its edges) 92 % of the occupancy method's appearing
// candidates were such points (by the simulator's `edge` truth).
//
// The test follows ROS laser_filters' ScanShadowsFilter, made independent of scan order. A
// point's neighbours are the eight rays nearest its own in angle (a pixel's in a grid), among
// those within neighbour_deg; farther ones would judge too coarsely. Two neighbours veil when the
// line between them is within min_angle_deg of the nearer one's ray, and support each other
// otherwise. A point is veiled when some neighbour veils it and fewer than two support it. A point
// on a surface has neighbours on the same surface, whose lines to it run along the surface, so it
// is kept unless the surface is seen at more than 90 - min_angle_deg degrees of incidence (ranges
// there are unreliable anyway); a point on a thin rail keeps its neighbours along the rail. Two
// supporters, not one, because the mixed pixels along one edge have ranges spread over the gap and
// one of them now and then lands within the angle of another, hardly ever of two. A point no
// neighbour veils is kept. Neighbours are found in a grid over unit ray directions, so the test
// needs no organised cloud and has no trouble at the poles of a tilting or sweeping scanner.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

namespace mapdiff {

struct VeilConfig {
    double neighbour_deg = 1.0;   // rays this close are neighbours (several sensor steps)
    double min_angle_deg = 20.0;  // ScanShadowsFilter's min_angle (occupancy.hpp: why 20)
    int neighbours = 8;           // nearest rays judged
};

// 1 for each point i with test[i] set that is veiled by its neighbours among all `points`
// (non-finite points are never neighbours); 0 elsewhere. `sensor` is where the rays start.
std::vector<std::uint8_t> veiled_points(std::span<const Eigen::Vector3f> points,
                                        std::span<const std::uint8_t> test,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads);
// The same with every point tested.
std::vector<std::uint8_t> veiled_points(std::span<const Eigen::Vector3f> points,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads);

// The surface each veiled point belongs to: a mixed pixel's range lies between the two surfaces
// its beam straddles, and it is a sample of the one it lies nearer to (the simulator labels it so
// too, sim/sensors.cpp). For each point i with veiled[i] set, the neighbour it veils with (of its
// nearest rays, as above) that is not veiled itself and whose range is nearest i's, ties to the
// lower index; -1 where there is none, and for every other point. Whether a neighbour is veiled
// is judged here, over all points, so `veiled` only names the points to look at.
std::vector<std::int64_t> veil_surfaces(std::span<const Eigen::Vector3f> points,
                                        std::span<const std::uint8_t> veiled,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads);

// The veil grown by its neighbours in space: 1 where `veiled` is, and on each other finite point
// more than half of whose `neighbours` nearest finite points are veiled. Mixed
// pixels come in veils, sheets of points along the rays behind an edge; the ray test above misses
// some of them (two neighbours on one ray line up as a surface), and those lie among the veil's
// other points, where a surface point has its own surface's points nearest. On the simulated
// office most points it adds are surface points beside a veil, not mixed pixels (19 to 29 % carry
// the simulator's `edge` flag), and it adds 4 of the 33 leftovers a light component was fitted to
// (docs/reproduction.md, "veil_grow, traced"); gmm-sdp's option veil_grow, off by default. One
// pass: a point is judged by the filter's flags, not by grown ones.
std::vector<std::uint8_t> grown_veil(std::span<const Eigen::Vector3f> points,
                                     std::span<const std::uint8_t> veiled,
                                     int neighbours,
                                     int threads);

// A point at its own sensor is no return: drivers write a beam that came back with nothing as
// 0 0 0 in the sensor's frame (the real Velodyne pair: 5,032 and 5,107 such points). Compared,
// they are a heap at each sensor, new on one side and gone on the other wherever the two sensors
// stand apart. 1 mm: nearer than any scanner's minimum range, farther than a pose's float
// rounding. Every method leaves them out where the sensor is known (gmm-sdp, methods/platform.hpp).
inline constexpr double kAtSensor_m = 1e-3;

// 1 on each point closer than range_m to `sensor` (returns from the scanner's own platform,
// inside its minimum range), and always on those at it (within kAtSensor_m, whatever range_m).
// Non-finite points: 0.
std::vector<std::uint8_t> near_sensor(std::span<const Eigen::Vector3f> points,
                                      const Eigen::Vector3f& sensor,
                                      double range_m);

// A copy of `points` with the flagged ones made NaN, which every consumer of points skips
// (an empty `flagged` flags none).
std::vector<Eigen::Vector3f> without_flagged(std::span<const Eigen::Vector3f> points,
                                             std::span<const std::uint8_t> flagged);

}  // namespace mapdiff
