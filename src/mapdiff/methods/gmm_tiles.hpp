#pragma once
// gmm-sdp, split-EM tile by tile: the ground plane cut into squares of tile_size_m (columns of
// any height: cubes would cut floors and ceilings, which lie at round heights, into slivers of a
// few points whose single Gaussian stands up into the room), one split-EM with its
// own MDL selection (gmm_split_em.hpp, eq. 6 with that tile's N) per tile, and the mixtures put
// together as one, each component's weight scaled by its tile's share of the points:
//     p(x) = sum_tiles (N_tile / N) sum_i pi_i phi(x | theta_i).
//
// Why: one mixture's EM evaluates every component at every point in every pass, so its cost
// grows with N k, and k itself with the scene; per tile it grows with N_tile k_tile, and tiles
// run in parallel. Per tile the same MDL rule picks as many components as that tile's geometry
// needs (a bare floor tile keeps one or two), so the count still follows the data; it grows with
// the map. On the simulated office (docs/reproduction.md) 2 m tiles build 5 times faster than
// one mixture with the same or better kappa; but on real pairs, where the scan samples the
// surfaces along other rings or from another place, the tighter per-tile components flag 2 to
// 7 times more of a static scene (docs/real-data.md). So the default, tile_size_m = 0, fits one
// mixture, as the paper does; tiles are for dense, well-aligned data and large maps.
//
// A tile with fewer than two components' worth of points gets one Gaussian, their sample mean
// and covariance (regularised), so that no reference point is left unmodelled. Tiles are fitted
// in key order, each on one thread, so the result does not depend on the thread count.

#include <Eigen/Core>
#include <span>

#include "mapdiff/core/context.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/methods/gmm_split_em.hpp"

namespace mapdiff::gmm {

struct TiledResult {
    SplitEmResult fit;  // the joint mixture; cost and log-likelihood summed over the tiles
    std::size_t tiles = 0;
};

Expected<TiledResult> split_em_tiled(std::span<const Eigen::Vector3f> points,
                                     const SplitEmSettings& settings,
                                     double tile_size_m,
                                     const RunContext& ctx);

}  // namespace mapdiff::gmm
