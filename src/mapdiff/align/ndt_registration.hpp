#pragma once
// Point-to-distribution NDT registration (Magnusson 2009, chapter 6): the score of a pose is the
// sum over scan points of a Gaussian-plus-uniform likelihood in the reference's NDT cells
// (eq. 6.8-6.9), maximised by Newton steps on its gradient and Hessian (eq. 6.12-6.13).

#include <Eigen/Core>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/common.hpp"
#include "mapdiff/align/icp.hpp"
#include "mapdiff/core/ndt_cell.hpp"

namespace mapdiff::align {

// One resolution of the reference's NDT map with the mixture constants d1 < 0, d2 of eq. 6.8.
struct NdtLevel {
    VoxelMap<NdtCell> map{1.0};
    double d1 = 0.0;
    double d2 = 0.0;
};

NdtLevel make_ndt_level(const PointCloud& reference_local,
                        double resolution_m,
                        double outlier_ratio,
                        int threads);

// Score of the points moved by `pose` (eq. 6.9 summed over the cell holding each point and its
// 6 face neighbours); with `system`, also the gradient (g) and Hessian (H) of the score.
double ndt_score(const NdtLevel& level,
                 const std::vector<Eigen::Vector3f>& points,
                 const Eigen::Isometry3d& pose,
                 int threads,
                 LinearSystem* system = nullptr);

// Newton refinement over the levels (coarsest first, level i scored in ndt[i]). With `remap`,
// every step is projected onto its well-constrained directions (degeneracy.hpp).
Estimate ndt_refine(const std::vector<NdtLevel>& ndt,
                    const std::vector<ScanLevel>& levels,
                    const Eigen::Isometry3d& initial,
                    const AlignConfig& cfg,
                    int threads,
                    const Constraint* remap = nullptr);

}  // namespace mapdiff::align
