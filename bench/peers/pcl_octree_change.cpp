// PCL's OctreePointCloudChangeDetector as the peer of `mapdiff detect --method xor`: the indices of
// scan points in voxels that hold no reference point.
//
//   pcl_octree_change REFERENCE.pcd SCAN.pcd RESOLUTION OUT_INDICES.txt
//
// Prints one JSON line: load time (not compared), detect time (bounding box, both buffers,
// getPointIndicesFromNewVoxels) and the count of new points. The indices file has one scan
// index per line, ascending.
//
// Grid alignment: PCL keys a point as floor((p - min) / resolution) and, when the bounding box is
// not a power-of-two number of voxels on a side, grows it symmetrically by a fraction of a voxel,
// which shifts every voxel boundary. mapdiff keys floor(p / voxel_size). Defining the box with a
// minimum at a whole multiple of the resolution and a side of exactly 2^depth voxels leaves PCL
// nothing to grow, so both grids put their boundaries at integer multiples of the resolution.

#include <pcl/common/common.h>
#include <pcl/io/pcd_io.h>
#include <pcl/octree/octree_pointcloud_changedetector.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

namespace {

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point start) {
    return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// A cube of 2^depth voxels on a side, its minimum on a voxel boundary, holding both clouds.
void define_aligned_box(pcl::octree::OctreePointCloudChangeDetector<pcl::PointXYZ>& octree,
                        const Cloud& a,
                        const Cloud& b,
                        double resolution) {
    pcl::PointXYZ lo, hi, lo_b, hi_b;
    pcl::getMinMax3D(a, lo, hi);
    pcl::getMinMax3D(b, lo_b, hi_b);
    const double min[3] = {std::min(lo.x, lo_b.x), std::min(lo.y, lo_b.y), std::min(lo.z, lo_b.z)};
    const double max[3] = {std::max(hi.x, hi_b.x), std::max(hi.y, hi_b.y), std::max(hi.z, hi_b.z)};
    double key_min[3];
    long extent = 2;
    for (int i = 0; i < 3; ++i) {
        key_min[i] = std::floor(min[i] / resolution) - 1;  // one spare voxel below
        extent = std::max(extent, static_cast<long>(std::floor(max[i] / resolution) + 2 -
                                                    key_min[i]));  // and one above
    }
    long side = 1;
    while (side < extent) side *= 2;
    octree.defineBoundingBox(key_min[0] * resolution, key_min[1] * resolution,
                             key_min[2] * resolution, (key_min[0] + side) * resolution,
                             (key_min[1] + side) * resolution, (key_min[2] + side) * resolution);
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 5) {
        std::fprintf(stderr, "usage: %s REFERENCE.pcd SCAN.pcd RESOLUTION OUT_INDICES.txt\n",
                     argv[0]);
        return 2;
    }
    const double resolution = std::stod(argv[3]);
    auto reference = std::make_shared<Cloud>();
    auto scan = std::make_shared<Cloud>();
    const auto load_start = Clock::now();
    if (pcl::io::loadPCDFile(argv[1], *reference) < 0 || pcl::io::loadPCDFile(argv[2], *scan) < 0)
        return 1;
    const double load_ms = ms_since(load_start);

    const auto detect_start = Clock::now();
    pcl::octree::OctreePointCloudChangeDetector<pcl::PointXYZ> octree(resolution);
    define_aligned_box(octree, *reference, *scan, resolution);
    octree.setInputCloud(reference);
    octree.addPointsFromInputCloud();
    octree.switchBuffers();
    octree.setInputCloud(scan);
    octree.addPointsFromInputCloud();
    pcl::Indices new_points;
    octree.getPointIndicesFromNewVoxels(new_points);
    const double detect_ms = ms_since(detect_start);

    double min_x, min_y, min_z, max_x, max_y, max_z;
    octree.getBoundingBox(min_x, min_y, min_z, max_x, max_y, max_z);
    std::sort(new_points.begin(), new_points.end());
    std::ofstream out(argv[4]);
    for (auto i : new_points) out << i << '\n';
    std::printf(
        "{\"load_ms\": %.3f, \"detect_ms\": %.3f, \"new_points\": %zu, \"depth\": %u, "
        "\"box_min\": [%.9g, %.9g, %.9g], \"box_max\": [%.9g, %.9g, %.9g]}\n",
        load_ms, detect_ms, new_points.size(), octree.getTreeDepth(), min_x, min_y, min_z, max_x,
        max_y, max_z);
    return out ? 0 : 1;
}
