#pragma once
// Which directions of the 6-DoF pose the scan's geometry determines (Zhang, Kaess & Singh 2016,
// "On degeneracy of optimization-based state estimation problems", ICRA). The test looks at the
// point-to-plane normal equations J^T J at the final pose: each scan point within the inlier gate
// of the reference contributes the row a = [(r x n) / L, n], n the reference normal at its
// nearest point, r the point relative to the scan's centroid c and L the RMS of |r|. Centring
// makes rotation and translation separable; dividing by L makes both unitless; dividing by the
// number of inliers makes an eigenvalue the mean squared share of the normals along that
// direction (a box room gives about 1/3 per translation, a plane 0 for its three in-plane
// motions). Directions whose eigenvalue is below `min_information` are degenerate: their
// estimate is noise and the solvers slide along them (GICP's tangential terms and NDT's cell
// blobs give them spurious, not geometric, curvature, which is why the solvers' own Hessians are
// not used here).
//
// Solution remapping (Zhang et al., section IV): the update is projected onto the well-constrained
// eigenvectors, so degenerate directions keep the initial guess instead of drifting.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/common.hpp"
#include "mapdiff/align/icp.hpp"

namespace mapdiff::align {

// Accumulates the point-to-plane information of points (already moved by the pose) against
// their nearest target points within `gate`.
Constraint analyse_constraint(const IcpTarget& target,
                              const std::vector<Eigen::Vector3f>& moved,
                              double gate,
                              double min_information,
                              int threads);

// The normalised information and its eigen decomposition from the sums of the rows a a^T.
Constraint constraint_from_information(const Matrix6d& information,
                                       std::size_t inliers,
                                       const Eigen::Vector3d& centre,
                                       double scale_m,
                                       double min_information);

// Projects a step delta = (omega, v) (left increment about the origin) onto the well-constrained
// directions of `c`, rotations taken about `centre` (where the scan's centroid is now; c.centre
// at the analysed pose); with no weak direction it returns delta unchanged.
Vector6d remap_step(const Vector6d& delta, const Constraint& c, const Eigen::Vector3d& centre);

// "translation along (1.00, 0.00, 0.00); rotation about (0.00, 0.00, 1.00)": each weak
// direction as its dominant part (translation of the centroid or rotation about it).
std::string describe_weak_directions(const Constraint& c);

}  // namespace mapdiff::align
