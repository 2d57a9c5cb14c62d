#pragma once
// The ray-casting stage of the occupancy method: what the scan's beams tell about the reference
// map (the TRADR paper, Algorithm 1's ObsSpace).
//  - Disappearing candidates: the occupied map voxels some beam passed through or ended in; only
//    they can be reported gone ("unobserved means no change").
//  - Appearing candidates: scan points whose voxel the reference observed (occupied or free); a
//    point in space the reference never saw is not a change.
// Each beam is walked from the sensor to its point (voxel_traversal.hpp) over the map's own
// blocks, voxel by voxel only in blocks that hold an occupied voxel: the others (free space,
// unobserved space) are crossed in a few multiply-adds per axis, exactly as the plain walk would
// cross them, and not one at a time but a box of them at once (boxes of such cells of 32 voxels
// and of such blocks, grown once per map: in a hall, the air between the pillars). Parallel over
// beams; marks only ever go from 0 to 1, so the result does not depend on the thread count.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "mapdiff/core/voxel.hpp"
#include "mapdiff/methods/occupancy_map.hpp"

namespace mapdiff::occupancy {

struct Visibility {
    std::vector<std::uint8_t> point_observed;  // per scan point: the reference observed its voxel
    std::vector<std::uint8_t> voxel_crossed;   // per occupied voxel (`occupied` order)
    std::uint64_t voxels_walked = 0;           // traversal steps over all beams
};

// What the ray casting reads of a map, built once per map (the model keeps one): the free boxes
// of cells and of blocks, and the blocks' occupied and observed masks packed together (in the
// map a block's mask sits beside its 512 log-odds, 2 KB apart from the next one's, so the walks
// missed the cache and the TLB on them). Every call takes the map it was built from, unchanged.
class BeamIndex {
  public:
    explicit BeamIndex(const OccupancyMap& map);
    // The voxel's number in map.occupied_keys() order, or -1 when it is not occupied.
    std::int64_t occupied_number(const OccupancyMap& map, const VoxelKey& k) const;
    // map.observed(k), from the packed masks.
    bool observed(const OccupancyMap& map, const VoxelKey& k) const;
    struct Impl;
    const Impl& impl() const { return *impl_; }

  private:
    std::shared_ptr<const Impl> impl_;
};

// `occupied` numbers the map's occupied voxels: in map.occupied_keys() order (the model's index)
// the marks are read off the packed masks in one pass; any other numbering goes through its hash.
// Beams longer than max_range_m (> 0) are followed only that far. `use[i] == 0` leaves point i out
// (no beam, not observed), e.g. ground points; an empty `use` keeps every point. `index`, when
// given, must be the map's; else one is built for this call.
Visibility cast_visibility(const OccupancyMap& map,
                           const VoxelMap<std::uint8_t>& occupied,
                           std::span<const Eigen::Vector3f> points,
                           std::span<const std::uint8_t> use,
                           const Eigen::Vector3f& sensor,
                           double max_range_m,
                           int threads,
                           const BeamIndex* index = nullptr);

}  // namespace mapdiff::occupancy
