#pragma once
// Point counts per voxel, and each point's voxel. Over a bounding box of at most
// max_dense_voxels voxels the counts live in one dense array (an index computation per point
// instead of a hash probe); larger extents fall back to a VoxelMap. Either way occupied voxels
// are numbered in order of their first point, so results do not depend on the backend.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

class VoxelCounts {
  public:
    static constexpr std::size_t kMaxDenseVoxels = std::size_t{1} << 23;  // 32 MiB of slots

    VoxelCounts() = default;
    static VoxelCounts of(std::span<const Eigen::Vector3f> points,
                          double voxel_size_m,
                          int threads,
                          std::size_t max_dense_voxels = kMaxDenseVoxels);

    double voxel_size_m() const { return voxel_size_m_; }
    std::size_t size() const { return keys_.size(); }
    bool dense() const { return dense_; }
    const std::vector<VoxelKey>& keys() const { return keys_; }           // occupied voxels
    const std::vector<std::uint32_t>& counts() const { return counts_; }  // their point counts
    const std::vector<std::int32_t>& point_voxel() const { return point_voxel_; }  // -1: NaN
    std::uint32_t count(const VoxelKey& key) const;    // 0 for empty voxels
    std::int64_t index_of(const VoxelKey& key) const;  // number in keys(), -1 for empty voxels

  private:
    double voxel_size_m_ = 1.0;
    bool dense_ = false;
    std::vector<VoxelKey> keys_;
    std::vector<std::uint32_t> counts_;
    std::vector<std::int32_t> point_voxel_;
    VoxelKey lo_;  // dense: the box's lowest voxel
    Eigen::Array3i dims_ = Eigen::Array3i::Zero();
    std::vector<std::int32_t> slot_;      // dense: occupied-voxel number per box voxel, -1 empty
    VoxelMap<std::uint8_t> sparse_{1.0};  // sparse: its cell index is the voxel's number
};

}  // namespace mapdiff
