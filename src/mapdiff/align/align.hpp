#pragma once
// Aligning a scan to the reference: point-to-plane ICP, NDT registration (Magnusson 2009) and,
// for a large initial error, an NDT particle filter (Katsura et al. 2019, section III) refined by
// NDT or ICP. Every method reports a fitness and whether it converged; a pose that did not
// converge is flagged with the reason, never returned as if it were right.

#include <Eigen/Geometry>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/context.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff::align {

enum class Method { Icp, Ndt, ParticleFilter };

std::string_view method_name(Method method);           // "icp", "ndt", "pf"
Expected<Method> parse_method(std::string_view name);  // the inverse

struct AlignConfig {
    // Shared
    double voxel_size_m = 0.1;       // finest voxel for the scan and the ICP reference
    int levels = 3;                  // coarse to fine; each coarser level doubles the sizes
    int max_iterations = 40;         // per level
    double min_inlier_ratio = 0.3;   // below: converged = false
    double inlier_distance_m = 0.0;  // fitness gate; 0: 3 * voxel_size_m
    double tolerance_m = 1e-4;       // convergence: the last step moved less than this
    double tolerance_rad = 1e-4;     // ... and turned less than this
    // ICP (GICP plane-to-plane, Geman-McClure weights, adaptive correspondence distance)
    double max_correspondence_m = 1.5;  // at the coarsest level; halves at each finer one
    double min_correspondence_m = 0.0;  // the gate never shrinks below this; 0: 2 voxels
    double kernel_scale_m = 0.0;        // Geman-McClure scale; 0: a third of the gate
    int normal_neighbours = 20;         // k of the point covariances
    // NDT (point-to-distribution, Magnusson 2009 chapter 6)
    double ndt_resolution_m = 0.5;    // finest cell size
    double ndt_outlier_ratio = 0.55;  // the uniform part of the mixture, eq. 6.8
    // Particle filter
    int pf_particles = 500;
    int pf_iterations = 30;
    double pf_range_xy_m = 2.5;      // initial spread: +- this in x and y
    double pf_range_yaw_deg = 50.0;  // +- this about z
    double pf_range_z_m = 0.2;
    double pf_range_tilt_deg = 3.0;  // roll and pitch
    int pf_scan_points = 1000;       // scan points scored per particle
    int seed = 1;
    std::string pf_refine = "ndt";  // "ndt" or "icp", run after the filter
};

std::string validate(const AlignConfig& cfg);  // empty when fine

struct AlignResult {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // scan -> reference (world)
    double fitness = 0.0;  // share of fine scan points within inlier_distance_m of the reference
    double rmse_m = 0.0;   // of those inliers' nearest-point distances
    double inlier_ratio = 0.0;  // the same share as fitness (Open3D's "fitness")
    int iterations = 0;         // all levels, all stages
    bool converged = false;
    std::string message;  // why not converged, or a summary
    double time_ms = 0.0;
};

// The pose that maps `scan` (world coordinates) onto `reference`, starting from `initial`.
// Errors are bad input only (empty clouds, invalid config); failing to converge is a result with
// converged = false and the reason in message.
Expected<AlignResult> align(const PointCloud& reference,
                            const PointCloud& scan,
                            const Eigen::Isometry3d& initial,
                            Method method,
                            const AlignConfig& cfg,
                            const RunContext& ctx);

}  // namespace mapdiff::align
