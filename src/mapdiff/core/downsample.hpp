#pragma once

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

// Voxel-grid downsampling: one point per occupied voxel at the centroid of its finite points.
// Voxels are emitted in order of their first point, so the result is deterministic. Fields are
// not carried (a centroid has no single intensity or ring); origin and sensor pose are kept.
PointCloud voxel_downsample(const PointCloud& cloud, double voxel_size_m);

}  // namespace mapdiff
