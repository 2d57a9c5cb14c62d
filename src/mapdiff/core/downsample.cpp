#include "mapdiff/core/downsample.hpp"

#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

namespace {
struct CentroidCell {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::uint32_t count = 0;
};
}  // namespace

PointCloud voxel_downsample(const PointCloud& cloud, double voxel_size_m) {
    VoxelMap<CentroidCell> grid(voxel_size_m);
    grid.reserve(cloud.size() / 4 + 16);
    for (const auto& p : cloud.points) {
        if (!is_finite(p)) continue;
        auto& cell = grid[grid.key_of(p)];
        cell.sum += p.cast<double>();
        ++cell.count;
    }
    PointCloud out;
    out.origin = cloud.origin;
    out.sensor_pose = cloud.sensor_pose;
    out.points.reserve(grid.size());
    for (const auto& cell : grid.cells())
        out.points.push_back((cell.sum / static_cast<double>(cell.count)).cast<float>());
    out.width = static_cast<std::uint32_t>(out.points.size());
    return out;
}

}  // namespace mapdiff
