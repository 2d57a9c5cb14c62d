#pragma once
// What the three NDT change detectors (ndt-sdp, ndt-l2, ndt-class) share: the NDT map of the
// reference (cells from core/ndt_cell, optionally on overlapping grids), the fast voxelisation of
// a scan into NDT cells with each point's cell, the "observed" test for the reference side, and
// the versioned binary model file.
//
// Overlapping grids (Katsura et al. 2019, Section IV-B; Magnusson 2009): eight grids of the same
// voxel size, offset from each other by half a voxel along each axis, so every point lies in
// eight voxels. Their voxels are keyed by their centre in half-voxel units, h = centre / (s/2):
// voxel k of the base grid has h = 2k + 1 (all odd), a voxel of a shifted grid has an even h
// along each shifted axis. The 27 map voxels around scan voxel k are then h = 2k + 1 + d, d in
// {-1, 0, 1}^3: the ones whose centres lie within half a voxel of the scan voxel's centre.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/ndt_cell.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff::ndt {

struct NdtMap {
    double voxel_size_m = 0.4;
    int min_points = 6;
    double min_eigen_ratio = 0.01;
    bool overlapped = false;  // keys are half-voxel centres h (see above), else base-grid keys
    // The reference's origin: cells are relative to it, so scans must be too (model files keep it).
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    VoxelMap<NdtCell> cells{0.4};  // only cells with at least min_points points
    // For each reference point, the index in `cells` of its base-grid cell, or -1 (NaN point or a
    // voxel with fewer than min_points points). Lets the reference side be reported per point.
    std::vector<std::int32_t> point_voxel;
};

// The reference's NDT map (build_ndt_map per grid; eight grids when overlapped).
NdtMap build_map(const PointCloud& reference,
                 double voxel_size_m,
                 int min_points,
                 double min_eigen_ratio,
                 bool overlapped,
                 int threads);

// The base-grid key of a map cell key (identity unless the map is overlapped), and whether the
// cell lies on the base grid at all.
inline bool on_base_grid(const NdtMap& map, const VoxelKey& key) {
    return !map.overlapped || ((key.x & 1) && (key.y & 1) && (key.z & 1));
}
inline VoxelKey base_key(const NdtMap& map, const VoxelKey& key) {
    if (!map.overlapped) return key;
    return {(key.x - 1) / 2, (key.y - 1) / 2, (key.z - 1) / 2};  // exact: key is odd
}
inline VoxelKey map_key(const NdtMap& map, const VoxelKey& base) {
    return map.overlapped ? VoxelKey{2 * base.x + 1, 2 * base.y + 1, 2 * base.z + 1} : base;
}

// A scan cut into voxels: every voxel with at least one point (count set; mean, covariance,
// eigen decomposition and inverse only where count >= min_points), and each point's voxel index
// (-1 for NaN points). Voxels are numbered in order of their first point. Points are grouped
// first (a dense box of slots indexed by key, a hash only for boxes too large to clear), then
// summed in double about each voxel's first point, so point order costs nothing
// (ndt_voxelise.cpp).
struct ScanCells {
    VoxelMap<NdtCell> cells{0.4};
    std::vector<std::int32_t> point_voxel;
};
ScanCells voxelise(const PointCloud& scan,
                   double voxel_size_m,
                   int min_points,
                   double min_eigen_ratio);

// True when the scan has a point in base-grid voxel `base` or one of its 26 neighbours: the
// reference side of a voxel is only judged where the scan looked (within one voxel of a point).
bool observed(const ScanCells& scan, const VoxelKey& base);

// The model file: "MDNDTMAP" magic, uint32 version (2), voxel size, min points, eigen ratio,
// overlapped flag, origin (3 doubles; version 1 files have none and read as origin 0), cell count,
// cells (key, count, mean, covariance; the eigen decomposition and the inverse are recomputed on
// load, exactly as at build time), reference point count and point_voxel. Little-endian. Errors
// name the file.
std::string serialize(const NdtMap& map);
Expected<NdtMap> deserialize(std::string_view bytes, const std::string& name);
Expected<void> save_model(const std::filesystem::path& path, const NdtMap& map);
Expected<NdtMap> load_model(const std::filesystem::path& path);

// The checks every NDT method makes of its cell settings; empty when they are fine.
std::string validate_cell_settings(double voxel_size_m, int min_points, double min_eigen_ratio);

}  // namespace mapdiff::ndt
