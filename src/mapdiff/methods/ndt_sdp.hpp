#pragma once
// ndt-sdp: 3D-NDT spatial difference probability (Andreasson et al. 2007, the 3D-NDT baseline of
// Silva Filho et al. and of Katsura et al. 2019).
//
// The reference is cut into NDT cells (voxel_size_m; at least min_points = 6 points per cell as
// Silva Filho et al.). For a scan point x, the squared Mahalanobis distance
// to the Gaussian of each reference cell among the 27 around x's voxel is
//     d2_i(x) = (x - mu_i)^T Sigma_i^-1 (x - mu_i)      (Sigma_i regularised, see ndt_cell.hpp)
// and the spatial difference probability (probability=paper) is
//     p_diff(x) = 1 - exp(-min_i d2_i(x) / 2),
// one minus the Gaussian's unnormalised likelihood at x (Silva Filho et al. eq. 12 writes
// p_diff from exp((x - mu)^T Sigma^-1 (x - mu)); we take the form that is 0 at the mean and tends
// to 1 far away, with the conventional factor 1/2 of the normal density, and unnormalised so it
// does not depend on the cell's volume). The best of the 27 cells is used because a point near a
// voxel face is explained by the surface continuing in the next cell. A point with no reference
// cell among the 27 has p_diff = 1. The papers flag p_diff > 0.9, i.e. d2 > 2 ln 10 = 4.61.
//
// Defaults differ from the papers (voxel_size_m 0.2, probability chi2, threshold 0.99), because
// the papers' settings flag most of an unchanged real scan. For a point drawn from a cell's own
// 3D Gaussian, d2 follows a chi-square distribution with 3 degrees of freedom, so the paper's
// test d2 > 4.61 flags P(chi2_3 > 4.61) = 20 % of the points of every unchanged surface by
// construction. probability=chi2 reports p_diff = F_chi2_3(d2), the fraction of the cell's own
// points nearer than x, and threshold 0.99 flags d2 > 11.34: 1 % of an unchanged surface if the
// cells were exact. They are not at 0.1 m: a cell needs min_points points for its covariance, and
// the demo scene's 600 points/m2 put 6 on a 0.1 m plane cell on average (about half the cells
// have too few, and their points score 1), while on a Kinect frame 0.1 m cells are so thin that
// the next frame's depth noise puts the same wall many of their standard deviations away. 0.2 m
// cells hold four times the points and span the noise. Measured (tests/test_ndt.cpp, README):
// on the unchanged PCL Kinect pair the paper's settings flag 65 % of the finite scan points,
// chi2 + 0.99 alone 24 %, 0.2 m alone 27 %, both 1.9 %; on the demo scene (600 points/m2) the
// added box's recall goes from 1.00 to 0.95 while precision goes from 0.006 to 0.75.
// `--set probability=paper --set threshold=0.9 --set voxel_size_m=0.1` is the paper's method.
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
    double voxel_size_m = 0.20;  // 0.1 in the papers; see above
    int min_points = 6;
    double min_eigen_ratio = 0.01;     // covariance regularisation (Magnusson 2009)
    std::string probability = "chi2";  // chi2: F_chi2_3(d2) | paper: 1 - exp(-d2 / 2)
    double threshold = 0.99;           // p_diff above this is a change (0.9 in the papers)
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
// points. `chi_square`: F_chi2_3(d2), else 1 - exp(-d2 / 2). Exposed for tests.
std::vector<float> difference_probability(const VoxelMap<NdtCell>& cells,
                                          const std::vector<Eigen::Vector3f>& queries,
                                          int min_points,
                                          bool chi_square,
                                          int threads);
// The chi-square CDF with 3 degrees of freedom: erf(sqrt(x/2)) - sqrt(2x/pi) exp(-x/2).
double chi_square3_cdf(double x);
float chi_square3_cdf_float(float x);  // the same in float, for per-point scores

}  // namespace mapdiff::ndt_sdp
