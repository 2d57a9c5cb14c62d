#pragma once
// Generalized ICP (Segal, Haehnel & Thrun 2009, plane-to-plane: every point's covariance
// regularised to eigenvalues (eps, 1, 1) along its normal, eps = 1e-3), with Geman-McClure
// weights and a correspondence distance that shrinks with the residuals (as kiss-icp's adaptive
// threshold), coarse to fine. With the scan's covariances set to zero it is point-to-plane ICP.

#include <Eigen/Core>
#include <span>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/common.hpp"
#include "mapdiff/core/kdtree.hpp"

namespace mapdiff::align {

// The plane-regularised covariance at each of `queries` from its k nearest neighbours in
// `cloud` (`tree` is over `cloud`; zero where fewer than 3 neighbours). `cloud` may be finer than
// the queries: a voxel centroid then gets the local surface of the full-resolution points.
std::vector<Eigen::Matrix3f> plane_covariances(const std::vector<Eigen::Vector3f>& queries,
                                               const std::vector<Eigen::Vector3f>& cloud,
                                               const KdTree& tree,
                                               int neighbours,
                                               int threads);

// The normal (smallest eigenvector of the k-neighbourhood's covariance) of each point; zero
// where fewer than 3 neighbours.
std::vector<Eigen::Vector3f> plane_normals(const std::vector<Eigen::Matrix3f>& covariances,
                                           int threads);

// The reference as ICP sees it: points, their covariances, normals and a tree over the points.
struct IcpTarget {
    std::vector<Eigen::Vector3f> points;
    std::vector<Eigen::Matrix3f> covariances;
    std::vector<Eigen::Vector3f> normals;
    KdTree tree;
};

// `points` with covariances from their neighbours in `neighbourhood` (see plane_covariances), or
// in `points` themselves when it is null (one tree serves both).
IcpTarget make_icp_target(std::vector<Eigen::Vector3f> points,
                          const std::vector<Eigen::Vector3f>* neighbourhood,
                          int neighbours,
                          int threads);

// One scan level: its points, the voxel size they were downsampled to and (for ICP) their
// covariances.
struct ScanLevel {
    std::vector<Eigen::Vector3f> points;
    double voxel_m = 0.0;
    std::vector<Eigen::Matrix3f> covariances;
    double gate_m = 0.0;    // ICP: a fixed gate for this level; 0: adaptive (icp_refine)
    double kernel_m = 0.0;  // ICP: a fixed kernel scale with gate_m
    // ICP: when set, a pair whose residual (the Mahalanobis distance in metres, about the
    // point-to-plane distance) exceeds this is dropped, so that the kernel may be wide.
    double residual_gate_m = 0.0;
};

// Every level's covariances from neighbours in `neighbourhood`.
void add_covariances(std::span<ScanLevel> levels,
                     const std::vector<Eigen::Vector3f>& neighbourhood,
                     int neighbours,
                     int threads);

// Refines `initial` over the levels (coarsest first). The correspondence distance starts at
// cfg.max_correspondence_m / 2^level and follows 3 robust sigmas of the point distances, never
// below 2 voxels of the level; the kernel scale is a third of it. With `remap`, every step is
// projected onto its well-constrained directions (solution remapping, degeneracy.hpp).
Estimate icp_refine(const IcpTarget& target,
                    const std::vector<ScanLevel>& levels,
                    const Eigen::Isometry3d& initial,
                    const AlignConfig& cfg,
                    int threads,
                    const Constraint* remap = nullptr);

}  // namespace mapdiff::align
