#pragma once
// Local culling for culled_distances (occupancy_distance.hpp): whole groups of set points (map
// voxels, which come grouped by block) are left out of the index when no query can have one of
// them among its k nearest within its margin, tested from the group's bounding box alone.
//
// The bound. A group's points lie in an axis-aligned box [lo, hi]. whitened_bounds gives
// intervals of whitened range, arc (azimuth cos(elevation)) and elevation that hold every point
// p of the box *as to_spherical, whiten and whiten_with_copy compute them in float*, seam copies
// included:
//  - d = p - sensor is rounded per component (float subtraction, relative 2^-24, sign kept), so
//    the float d lies in the box of exact differences widened by a relative 1e-6;
//  - over that box (exact, in double) the range lies in [r_min, r_max] (nearest point, farthest
//    corner) and the horizontal distance in [h_min, h_max]; atan2(z, h) rises with z and, for
//    z >= 0, falls with h (rises for z < 0), so the elevation's extremes are atan2(z_lo, h_max
//    or h_min) and atan2(z_hi, h_min or h_max); the azimuth of a rectangle that does not hold
//    the sensor spans under pi and its extremes are at corners (taken relative to the centre's
//    azimuth). A rectangle that holds the sensor (h_min = 0) or straddles the seam (-pi) gets
//    any arc;
//  - float norm, hypot, atan2, cos and the whitening's product and quotient are each within a
//    few ulps (relative 1e-7; atan2 absolute 3e-7 rad), far below the slack added: relative
//    1e-5 on range, 1e-4 rad on both angles, 1e-6 on cos(elevation), relative 1e-5 plus 1e-4 on
//    the arc. A point within `seam margin` of +-pi (the test with 1e-3 rad slack) also has its
//    copy's arc, the azimuth shifted by -+2 pi.
// QueryCells files the whitened queries in a grid of cubes, each cell keeping the largest `need`
// of its queries and their box; clear_of(b) is true only if, for every non-empty cell, the
// distance between the box of its queries and b's intervals, sqrt(gap_r^2 + gap_u^2 + gap_e^2)
// per interval of arc, is at least the cell's need; the cells it does not visit (their nominal
// cubes, widened against rounding, as a query's cell is found in double) are more than the
// largest need away along one axis. So if
// clear_of(b), every query q and every float whitened point w of the group satisfy
// |q - w| >= need(q) exactly; the index's float distance (three squares, two sums, each rounded
// relatively by 2^-24) is then at least need(q)^2 (1 - 1e-6).

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "mapdiff/core/voxel.hpp"
#include "mapdiff/methods/occupancy_distance.hpp"

namespace mapdiff::occupancy {

// Intervals of whitened (range, arc, elevation) holding every point of a box, as the floats of
// whiten_with_copy (the point and its seam copy). arcs == 0: any arc.
struct WhitenedBounds {
    double r_lo = 0, r_hi = 0, e_lo = 0, e_hi = 0;
    int arcs = 0;
    double u_lo[3] = {0, 0, 0}, u_hi[3] = {0, 0, 0};
};

WhitenedBounds whitened_bounds(const Eigen::Vector3f& lo,
                               const Eigen::Vector3f& hi,
                               const Eigen::Vector3f& sensor,
                               const SphericalNoise& noise,
                               float seam_margin_rad);

// The runs of keys in one map block (OccupancyMap::block_of) in a key list, such as
// occupied_keys()'s (grouped by block), with the box of their centres.
std::vector<SetGroup> runs_by_block(std::span<const VoxelKey> keys,
                                    std::span<const Eigen::Vector3f> centres);

// A grid of cubes over whitened (range, arc, elevation) of queries, each with its largest need.
class QueryCells {
  public:
    // need[i] >= 0: whitened[i] is a query that must be at least need[i] from any group left out;
    // need[i] < 0 (or NaN): not a query.
    QueryCells(std::span<const Eigen::Vector3f> whitened, std::span<const float> need);
    bool empty() const { return count_ == 0; }
    // Every query at least its need from every point the bounds hold (the proof above).
    bool clear_of(const WhitenedBounds& b) const;

  private:
    double lo_[3] = {0, 0, 0}, cell_ = 1, slack_ = 0, reach_ = 0;
    std::int32_t n_[3] = {0, 0, 0};
    std::size_t count_ = 0;
    struct Cell {
        float need = -1.0f;                          // the largest need of its queries; -1: none
        float lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};  // its queries' box
    };
    std::vector<std::int32_t> slot_;  // per cell (r fastest, then u, then e): its box, or -1
    std::vector<Cell> boxes_;
};

}  // namespace mapdiff::occupancy
