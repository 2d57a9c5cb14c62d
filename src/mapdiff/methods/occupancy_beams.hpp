#pragma once
// The occupancy method's see-through test of the reference map (ours, not the TRADR paper's):
// how often the reference scans' own beams passed through each occupied voxel rather than ending
// in it.
//
// OctoMap's insertPointCloud updates a voxel once per scan, a hit winning over a miss, so a voxel
// a scan hit with one beam and crossed with thirty is as occupied as one it hit with all. Two
// kinds of such voxels fill the plant's false disappearing objects (docs/reproduction.md, Plant,
// session 9): a thin or edge surface filling a corner of its 7.5 cm voxel (a 5 cm handrail post:
// 18 to 39 reference beams ended in its voxels, 130 to 153 passed through them), and a stray
// return in free space (a mixed pixel the veil filter kept: 1 beam ended, 21 to 35 passed). A
// sortie's beam passing through such a voxel is what the reference already saw, not a change:
// with the UTM-30LX's 1.5 deg between scan lines (6 sigma of azimuth) its nearest reading point
// is a line away, so Equation 1's D^2 is large although nothing moved. The test: an occupied
// voxel is see-through when, of the reference beams that reached it, fewer than a fraction
// `min_hit_fraction` ended in it; the detector then never reports it gone (it stays occupied
// for the appearing side). A solid surface seen face-on ends nearly every beam that reaches it.
//
// Beams are counted one by one over the finished map (after every reference scan went in), on
// the same points insert_scan took; the walk visits only blocks holding an occupied voxel.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "mapdiff/core/voxel.hpp"
#include "mapdiff/methods/occupancy_map.hpp"

namespace mapdiff::occupancy {

// Per occupied voxel (the numbering `occupied` gives): reference beams that ended in it and
// beams that passed through it.
struct BeamCounts {
    std::vector<std::uint32_t> ended, passed;
};

BeamCounts zero_counts(std::size_t occupied_voxels);

// Adds one reference scan's beams (sensor to each finite point, cut at max_range_m > 0, where
// the cut beam ends in no voxel) to `counts`. Parallel over beams; counts do not depend on the
// thread count.
void count_beams(const OccupancyMap& map,
                 const VoxelMap<std::uint8_t>& occupied,
                 std::span<const Eigen::Vector3f> points,
                 const Eigen::Vector3f& sensor,
                 double max_range_m,
                 int threads,
                 BeamCounts& counts);

// 1 where fewer than min_hit_fraction of the beams that reached the voxel ended in it (a voxel
// no beam reached, e.g. from an OctoMap file, is not see-through).
std::vector<std::uint8_t> see_through(const BeamCounts& counts, double min_hit_fraction);

}  // namespace mapdiff::occupancy
