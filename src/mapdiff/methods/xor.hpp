#pragma once
// xor / xor-overlap: occupied-voxel XOR, the voxel baselines of Katsura et al. 2019 (Table III).
//
// xor: a scan voxel that holds at least min_points scan points but not min_points reference points
// is new; a reference voxel occupied in the map but not in the scan is gone. xor-overlap: a voxel
// is matched when any of the 27 voxels around it is occupied in the other cloud, which absorbs
// quantisation and small pose errors at the price of missing changes thinner than a voxel.
//
// What it can say about the reference side: only reference voxels near scan points count as
// observed (those in or next to a cell of side observed_radius_m that holds scan points, so
// within observed_radius_m always and up to about 3.5 times that at most); the rest are never
// reported gone. Like c2c it has no rays, so a reference voxel hidden behind a scan surface
// within that radius can be reported gone.

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/core/voxel_counts.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::xor_ {

struct Config {
    double voxel_size_m = 0.10;
    int min_points = 1;              // points a voxel needs to count as occupied
    double observed_radius_m = 1.0;  // reference voxels this close to scan points are observed
    bool overlap = false;            // xor-overlap: match against the 27 neighbouring voxels
    bool removed = true;
};

struct Model {
    VoxelCounts occupancy;  // point counts per reference voxel, and each point's voxel
};

const std::vector<Param<Config>>& params();
std::string validate(const Config& config);
Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx);
Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx);

}  // namespace mapdiff::xor_
