#pragma once
// ndt-sdp: 3D-NDT spatial difference probability (Andreasson et al. 2007, the 3D-NDT baseline of
// Silva Filho et al. and of Katsura et al. 2019).
//
// The reference is cut into NDT cells (voxel_size_m, 0.1 m as Silva Filho et al.; at least
// min_points = 6 points per cell as there). For a scan point x, the squared Mahalanobis distance
// to the Gaussian of each reference cell among the 27 around x's voxel is
//     d2_i(x) = (x - mu_i)^T Sigma_i^-1 (x - mu_i)      (Sigma_i regularised, see ndt_cell.hpp)
// and the spatial difference probability is
//     p_diff(x) = 1 - exp(-min_i d2_i(x) / 2),
// one minus the Gaussian's unnormalised likelihood at x (Silva Filho et al. eq. 12 writes
// p_diff from exp((x - mu)^T Sigma^-1 (x - mu)); we take the form that is 0 at the mean and tends
// to 1 far away, with the conventional factor 1/2 of the normal density, and unnormalised so it
// does not depend on the cell's volume). The best of the 27 cells is used because a point near a
// voxel face is explained by the surface continuing in the next cell. A point with no reference
// cell among the 27 has p_diff = 1. Changed when p_diff > threshold (0.9, as both papers), i.e.
// when the point is more than sqrt(2 ln 10) = 2.15 standard deviations from every nearby cell.
//
// Reference side, by swapping roles (DESIGN.md): the scan is cut into NDT cells of the same size
// and each reference cell's mean is scored against the scan's Gaussians the same way; every
// point of that reference cell gets its cell's p_diff (the model keeps cells, not points). Only
// reference points whose voxel or one of its 26 neighbours holds scan points are observed; the
// others are never reported gone. Without rays it cannot tell gone from occluded within that voxel
// neighbourhood. Reference points in voxels with fewer than min_points points have no cell and are
// not reported.

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/methods/ndt_map.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::ndt_sdp {

struct Config {
    double voxel_size_m = 0.10;
    int min_points = 6;
    double min_eigen_ratio = 0.01;  // covariance regularisation (Magnusson 2009)
    double threshold = 0.9;         // p_diff above this is a change
    bool removed = true;
};

using Model = ndt::NdtMap;

const std::vector<Param<Config>>& params();
std::string validate(const Config& config);
Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx);
Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx);

// p_diff of each query point against the cells of `cells` (base grid) around it; NaN for NaN
// points. Exposed for tests.
std::vector<float> difference_probability(const VoxelMap<NdtCell>& cells,
                                          const std::vector<Eigen::Vector3f>& queries,
                                          int min_points,
                                          int threads);

}  // namespace mapdiff::ndt_sdp
