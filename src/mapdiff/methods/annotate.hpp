#pragma once
// Turning a ChangeResult into the clouds the CLI contract writes (DESIGN.md): every input point,
// in input order, plus `change` (uint8) and `score` (float32).

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

// The scan as given (its own frame and fields) with change, score and the method's extra fields;
// or, when the result reports at other points (result.output_points, e.g. m3c2's core points, in
// the reference frame), those points with the same fields.
PointCloud annotate_scan(const PointCloud& scan, const ChangeResult& result);

// The reference points, or the occupied voxel centres when the method reports per voxel, with
// change (1 = gone), score and observed (1 = the scan saw that place).
PointCloud annotate_reference(const PointCloud& reference, const ChangeResult& result);

}  // namespace mapdiff
