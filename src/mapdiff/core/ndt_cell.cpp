#include "mapdiff/core/ndt_cell.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <vector>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff {

NdtCell make_ndt_cell(const Eigen::Vector3f* points,
                      const std::uint32_t* order,
                      std::size_t count,
                      double min_eigen_ratio) {
    NdtCell cell;
    cell.count = static_cast<std::uint32_t>(count);
    if (count == 0) return cell;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < count; ++i) sum += points[order[i]].cast<double>();
    cell.mean = sum / static_cast<double>(count);
    if (count < 2) return cell;
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < count; ++i) {
        const Eigen::Vector3d d = points[order[i]].cast<double>() - cell.mean;
        scatter.noalias() += d * d.transpose();
    }
    return ndt_cell_from_moments(cell.count, cell.mean, scatter / static_cast<double>(count - 1),
                                 min_eigen_ratio);
}

NdtCell ndt_cell_from_moments(std::uint32_t count,
                              const Eigen::Vector3d& mean,
                              const Eigen::Matrix3d& covariance,
                              double min_eigen_ratio) {
    NdtCell cell;
    cell.count = count;
    cell.mean = mean;
    if (count < 2) return cell;
    cell.covariance = covariance;
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cell.covariance);
    cell.eigenvalues = eig.eigenvalues();
    cell.eigenvectors = eig.eigenvectors();
    // Regularisation (Magnusson 2009, section 6.2): no eigenvalue below ratio * largest.
    const double floor_value = std::max(cell.eigenvalues(2) * min_eigen_ratio, 1e-12);
    const Eigen::Vector3d clamped = cell.eigenvalues.cwiseMax(floor_value);
    cell.inverse =
        cell.eigenvectors * clamped.cwiseInverse().asDiagonal() * cell.eigenvectors.transpose();
    return cell;
}

VoxelMap<NdtCell> build_ndt_map(const PointCloud& cloud,
                                double voxel_size_m,
                                int min_points,
                                double min_eigen_ratio,
                                int threads) {
    // Pass 1: the voxel of every finite point (cells in order of first point).
    VoxelMap<std::uint32_t> counts(voxel_size_m);
    counts.reserve(cloud.size() / 8 + 16);
    std::vector<std::uint32_t> cell_of(cloud.size(), UINT32_MAX);
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        if (!is_finite(cloud.points[i])) continue;
        const std::uint32_t c = counts.insert(counts.key_of(cloud.points[i]));
        ++counts.cells()[c];
        cell_of[i] = c;
    }
    // Pass 2: points grouped by voxel (a counting sort keeps point order within a voxel).
    std::vector<std::uint32_t> start(counts.size() + 1, 0);
    for (std::size_t c = 0; c < counts.size(); ++c) start[c + 1] = start[c] + counts.cells()[c];
    std::vector<std::uint32_t> order(start.back());
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < cloud.size(); ++i)
        if (cell_of[i] != UINT32_MAX) order[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);
    // Pass 3: statistics per voxel, in parallel (each voxel writes only its own slot).
    std::vector<NdtCell> cells(counts.size());
    parallel_for_chunks(
        counts.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t c = begin; c < end; ++c) {
                const std::uint32_t n = counts.cells()[c];
                if (n < static_cast<std::uint32_t>(std::max(min_points, 1))) continue;
                cells[c] =
                    make_ndt_cell(cloud.points.data(), order.data() + start[c], n, min_eigen_ratio);
            }
        },
        256);
    VoxelMap<NdtCell> map(voxel_size_m);
    map.reserve(counts.size());
    for (std::size_t c = 0; c < counts.size(); ++c)
        if (cells[c].count > 0) map[counts.keys()[c]] = cells[c];
    return map;
}

}  // namespace mapdiff
