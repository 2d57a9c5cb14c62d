#pragma once
// sensor_msgs/PointCloud2 <-> mapdiff::PointCloud, the one conversion the bag reader and
// mapdiff_node share. A PointCloud2 reads the way a PCD file does (io/scalar_columns.hpp):
//  - x y z must be FLOAT32 or FLOAT64; float32 coordinates are the points bit for bit, float64
//    ones get the rounded centre of their bounding box as origin (UTM-sized coordinates keep
//    their precision);
//  - every other field is kept with its type under its name; a field with count k > 1 becomes
//    name_0 .. name_{k-1}; unnamed padding is skipped;
//  - width x height is kept: an organized cloud stays organized, NaN points stay in place (the
//    methods give them a NaN score), as the file readers keep them;
//  - big-endian data is byte-swapped.
// Writing: x y z as FLOAT32 for a zero origin, else FLOAT64 world coordinates (origin + point);
// then every field in order, packed. PointCloud2 has no 64-bit integers: such fields are
// written as FLOAT64.

#include <string>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "ros_msgs.hpp"

namespace mapdiff::ros1 {

// `name` starts every error message (e.g. "run.bag /points #3").
Expected<PointCloud> from_msg(const PointCloud2& msg, const std::string& name);

// The header is left for the caller (stamp, frame_id).
Expected<PointCloud2> to_msg(const PointCloud& cloud);

}  // namespace mapdiff::ros1
