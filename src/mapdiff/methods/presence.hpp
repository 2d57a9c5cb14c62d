#pragma once
// Presence over a sortie (ours, for change mapping; not in the TRADR paper): which occupied map
// voxels earlier scans of the sequence saw in place, and for each disappearing cluster of a new
// scan the share of its members they did.
//
// Why: on the plant most false disappearing objects are static posts and box edges seen at 8 to
// 19 m (docs/reproduction.md, Plant, session 9). The UTM-30LX's scan lines are 1.5 deg apart in
// azimuth (6 sigma), so a 20 cm post at that range is often hit by no line of a scan; the line
// that passes beside it crosses its edge voxels under a few centimetres of pose error (or a
// voxel only partly filled by the surface), its nearest reading is a line away and Equation 1's
// D^2 is large. From that scan alone this looks exactly like a removal. Other scans of the same
// sortie did hit the post. A removed object is never seen in place after it went. On the
// plant's seed 4 (every disappearing cluster of 5 or more voxels, the simulator's truth, "in
// place" read by D^2 as below): clusters with no member on a removed object have a median share
// of 1.0 seen in place by an earlier scan (81 % above 0.5); clusters mostly on removed objects a
// median of 0.14 (21 % above 0.5). Off by default: on the training seeds it changes nothing.
//
// "Seen in place" by a scan: a point of the scan lies in the voxel (a beam ended there). Not
// "observed with a small D^2": a removed object's low voxels lie within a few centimetres of the
// floor's readings, so by D^2 they look in place (on the training seeds that rule cost two of the
// 40 changes), while a beam ends in them only where they share a voxel with the floor. The memory
// counts scans per occupied voxel of the model; it is causal (earlier scans only), so changes are
// still reported as they are confirmed.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

struct Presence {
    std::vector<std::uint16_t> seen;     // per reference entry of the results: scans that saw it
    VoxelMap<std::uint32_t> entry{1.0};  // voxel -> reference entry, made on first use
};

// Sets seen_in_place of each disappearing cluster of `result` from `memory` (earlier scans),
// then adds this scan's: the entries (occupied voxel centres, `voxel_m` a side) holding one of
// `points` (the scan, in the frame of the entries). A result without reference entries, or
// whose count differs from the memory's (another model), leaves both unchanged.
void note_presence(Presence& memory,
                   ChangeResult& result,
                   std::span<const Eigen::Vector3f> points,
                   double voxel_m);

}  // namespace mapdiff
