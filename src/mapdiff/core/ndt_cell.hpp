#pragma once
// 3D-NDT cells (Biber & Strasser 2003, Magnusson 2009): the points of each voxel summarised by
// their mean and covariance. One cell type shared by NDT registration (align/), the particle
// filter's likelihood and the NDT change-detection methods (ndt-sdp, ndt-l2, ndt-class).

#include <Eigen/Core>
#include <cstdint>

#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

struct NdtCell {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();  // relative to the cloud's origin
    // Sample covariance (divided by count - 1), as measured: not regularised.
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    // Inverse of the regularised covariance: eigenvalues below min_eigen_ratio * largest are
    // raised to that value first (Magnusson 2009, section 6.2), so flat and linear cells stay
    // invertible. This is the matrix the NDT likelihood uses.
    Eigen::Matrix3d inverse = Eigen::Matrix3d::Zero();
    // Eigen decomposition of `covariance` (not regularised), eigenvalues ascending; column i of
    // eigenvectors belongs to eigenvalues(i). Column 0 is the normal of a planar cell.
    Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();
    Eigen::Matrix3d eigenvectors = Eigen::Matrix3d::Identity();
    std::uint32_t count = 0;
};

// The NDT map of `cloud`: voxels of voxel_size_m (keys as VoxelMap::key_of on the cloud's
// origin-relative points) holding at least min_points finite points (Magnusson uses 5 or more;
// 6 is the DESIGN default). Sums are taken in double over points relative to the cloud's origin,
// mean first and then the centred covariance, in point order within each cell, so the map is the
// same for any thread count. Cells appear in order of their first point.
VoxelMap<NdtCell> build_ndt_map(const PointCloud& cloud,
                                double voxel_size_m,
                                int min_points = 6,
                                double min_eigen_ratio = 0.01,
                                int threads = 0);

// The cell statistics of the given points (relative to one origin): count, mean, covariance,
// eigen decomposition and regularised inverse as documented on NdtCell. Needs 2 or more points
// for a covariance; with fewer, covariance and inverse are zero.
NdtCell make_ndt_cell(const Eigen::Vector3f* points,
                      const std::uint32_t* order,
                      std::size_t count,
                      double min_eigen_ratio);

// The cell with the given moments: eigen decomposition (ascending) and the regularised inverse
// computed exactly as make_ndt_cell does (for cells accumulated elsewhere, or loaded from a file).
NdtCell ndt_cell_from_moments(std::uint32_t count,
                              const Eigen::Vector3d& mean,
                              const Eigen::Matrix3d& covariance,
                              double min_eigen_ratio);

}  // namespace mapdiff
