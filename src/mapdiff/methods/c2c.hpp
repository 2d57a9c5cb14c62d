#pragma once
// c2c: cloud-to-cloud nearest-neighbour distance, thresholded (CloudCompare's C2C, Girardeau-
// Montaut et al. 2005, as the baseline of the occupancy-map paper).
//
// What it can say: a scan point farther than threshold_m from every reference point is new. A
// reference point farther than threshold_m from every scan point is gone, but only where the scan
// looked: a reference point with no scan point within observed_radius_m is reported unobserved
// (reference_observed = 0) and never as gone, because c2c has no notion of what the sensor saw.
// Without rays it cannot tell "gone" from "hidden behind something closer": occluded reference
// points within observed_radius_m of scan points can be reported gone.

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/core/kdtree.hpp"
#include "mapdiff/core/voxel_counts.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::c2c {

struct Config {
    double threshold_m = 0.10;       // changed when the nearest neighbour is farther
    double max_distance_m = 1.0;     // scores are exact below this and clipped to it above
    double observed_radius_m = 1.0;  // a reference point is observed if a scan point is this close
    bool removed = true;             // also compute the reference side (needs a scan kd-tree)
    // false: a point with a neighbour in its own cell of side threshold_m / sqrt(3) is settled
    // at once (that neighbour is within the threshold), and its score is the distance to that
    // neighbour, an upper bound <= threshold_m. Scores above the threshold stay exact.
    bool exact_scores = false;
};

// One point index per occupied cell of side threshold_m / sqrt(3): any point in the cell of a
// query is within threshold_m of it, which settles most unchanged points without a tree search.
struct CellWitness {
    VoxelCounts cells;                       // empty when exact scores are asked for
    std::vector<std::uint32_t> first_point;  // a point of each occupied cell
};

struct Model {
    std::vector<Eigen::Vector3f> points;  // the reference's points
    std::unique_ptr<KdTree> tree;
    CellWitness witness;
};

const std::vector<Param<Config>>& params();
std::string validate(const Config& config);
Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx);
Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx);

}  // namespace mapdiff::c2c
