#pragma once
// Where `mapdiff sequence` takes its scans from: point-cloud files with a pose file, or a ROS bag
// (a PointCloud2 topic, poses from a topic of the bag or from a file, matched by time stamp).
// Both feed the same online pipeline, scan by scan.

#include <Eigen/Geometry>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff::cli {

struct ScanInput {
    std::vector<std::string> labels;       // per scan, for messages: its file, or "BAG /topic #i"
    std::vector<std::string> extensions;   // per scan, of its annotated output file
    std::vector<Eigen::Isometry3d> poses;  // per scan: scan frame -> world
    std::vector<std::optional<double>> stamps;    // per scan, seconds, when it has one
    std::function<PointCloud(std::size_t)> load;  // scan i; throws Failure naming it
    // For summary.json: what was read.
    std::string scans_source, poses_source;
};

// --scans DIR|LIST --poses FILE: one pose per scan, in order.
ScanInput file_scan_input(const std::string& scans, const std::string& poses);

struct BagInputOptions {
    std::string bag, topic;
    std::string pose_topic;  // or
    std::string poses_file;  // TUM, matched by stamp; KITTI, in order
    double pose_tolerance_s = 0.05;
};

// --bag FILE --topic T (--pose-topic P | --poses FILE).
ScanInput bag_scan_input(const BagInputOptions& options);
// Throws Failure "built without ROS" in a build without ROS 1 (MAPDIFF_BUILD_ROS off).
void require_bag_support(const std::string& bag);

}  // namespace mapdiff::cli
