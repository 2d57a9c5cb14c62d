#pragma once
// ndt-l2: L2 distance between the scan's NDT cell and the map's cell in the same voxel (Saarinen
// et al. 2013, NDT-OM; the L2 baseline of Katsura et al. 2019, Table III).
//
// For two Gaussians f = N(mu1, S1), g = N(mu2, S2) (regularised covariances) the L2 distance
// ||f - g||^2 = <f,f> + <g,g> - 2<f,g> has the closed form <f,g> = N(mu1; mu2, S1 + S2),
// <f,f> = N(0; 0, 2 S1). It has units of 1/m^3, so we normalise it by <f,f> + <g,g>:
//     D = 1 - 2 <f,g> / (<f,f> + <g,g>)
//       = 1 - 2 |S1+S2|^-1/2 exp(-(mu1-mu2)^T (S1+S2)^-1 (mu1-mu2) / 2)
//             / (|2 S1|^-1/2 + |2 S2|^-1/2),
// which lies in [0, 1] (Cauchy-Schwarz), is 0 only for equal Gaussians, and does not depend on
// the voxel size. For equal shapes shifted by delta it is 1 - exp(-delta^T S^-1 delta / 4), so
// the default threshold 0.5 flags a shift of more than 1.67 standard deviations. A scan cell with
// no map cell in its voxel has D = 1; a scan voxel with fewer than min_points points is not
// judged (too few points for a Gaussian). Voxel 0.4 m as in Katsura et al.'s comparison.
//
// Reference side: a map cell is observed when the scan has points in its voxel or one of the 26
// around it; it is gone when the scan's cell in the same voxel is absent or differs (D above the
// threshold). A scan voxel there with 1 to min_points - 1 points leaves it unjudged. Points of the
// map cell get its verdict. No rays: occluded cells next to scan points can be reported gone.

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/methods/ndt_map.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::ndt_l2 {

struct Config {
    double voxel_size_m = 0.4;
    int min_points = 6;
    double min_eigen_ratio = 0.01;
    double threshold = 0.5;  // normalised L2 distance above this is a change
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

// The normalised L2 distance D of two cells (see above), from their means and regularised
// inverses. Exposed for tests.
double l2_distance(const NdtCell& a, const NdtCell& b);

}  // namespace mapdiff::ndt_l2
