#pragma once
// Aligning a scan to the reference: point-to-plane ICP, NDT registration (Magnusson 2009) and,
// for a large initial error, an NDT particle filter (Katsura et al. 2019, section III) refined by
// NDT or ICP. Every method reports a fitness and whether it converged; a pose that did not
// converge is flagged with the reason, never returned as if it were right.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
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
    // Degeneracy (Zhang, Kaess & Singh 2016): a direction of the pose whose normalised
    // point-to-plane information (mean squared share of the normals along it, see
    // degeneracy.hpp) is below this is not determined by the scan: result degenerate.
    double degenerate_min_information = 0.02;
    // Solution remapping: when degenerate, refine again from the initial pose with every step
    // projected onto the well-constrained directions, so the weak ones keep the initial guess.
    bool remap_degenerate = true;
    // ICP (GICP plane-to-plane, Geman-McClure weights, adaptive correspondence distance)
    double max_correspondence_m = 1.5;  // at the coarsest level; halves at each finer one
    double min_correspondence_m = 0.0;  // the gate never shrinks below this; 0: 2 voxels
    double kernel_scale_m = 0.0;        // Geman-McClure scale; 0: a third of the gate
    int normal_neighbours = 20;         // k of the point covariances
    // A last ICP level on about this many of the scan's own points (evenly strided, so at the
    // sensor's density; 0: none, the default), with a fixed gate and kernel wider than the voxel
    // levels': the voxel levels converge, this one removes the bias of voxel centroids. With it,
    // every level's covariances take their k neighbours from both clouds at full resolution
    // (covariance_voxel_m), not from the ICP voxels. It reaches fast_gicp's pose on the Velodyne
    // pair (relative.txt) but leaves sparse scans (a 20-line tilt sweep) farther from the truth
    // than the voxel levels alone; README, Alignment.
    int fine_points = 0;
    double covariance_voxel_m = 0.0;     // with fine_points: their cloud's voxel; 0: every point
    double fine_correspondence_m = 1.0;  // its gate
    double fine_kernel_scale_m = 1.0;    // its Geman-McClure scale
    // Its pairs count only with a residual (about the point-to-plane distance) below this: the
    // wide gate finds partners in sparse regions, this keeps new objects from pulling the pose.
    double fine_residual_gate_m = 0.25;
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

// Which pose directions the scan's geometry determines, at the final pose (degeneracy.hpp).
// Directions are 6-vectors (rotation about the centroid in radians times scale_m, translation
// of the centroid in metres), unit length.
struct Constraint {
    Eigen::Matrix<double, 6, 1> information = Eigen::Matrix<double, 6, 1>::Zero();     // ascending
    Eigen::Matrix<double, 6, 6> directions = Eigen::Matrix<double, 6, 6>::Identity();  // columns
    double condition = 0.0;   // largest / smallest information (infinity when smallest is 0)
    int weak_directions = 0;  // information below degenerate_min_information
    std::size_t inliers = 0;  // scan points that entered the analysis
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();          // centroid (reference-origin frame)
    Eigen::Vector3d centre_in_scan = Eigen::Vector3d::Zero();  // the same in the scan's frame
    double scale_m = 1.0;                                      // RMS distance of the points from it
    std::string weak;  // human-readable weak directions, empty when none
};

struct AlignResult {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // scan -> reference (world)
    double fitness = 0.0;  // share of fine scan points within inlier_distance_m of the reference
    double rmse_m = 0.0;   // of those inliers' nearest-point distances
    double inlier_ratio = 0.0;  // the same share as fitness (Open3D's "fitness")
    int iterations = 0;         // all levels, all stages
    bool converged = false;
    // The scan leaves at least one direction undetermined (then converged is false). With
    // remap_degenerate the pose was refined in the determined directions only and keeps the
    // initial pose in the others (usable with care: `--allow-degenerate`).
    bool degenerate = false;
    bool remapped = false;  // the pose is the remapped one
    Constraint constraint;
    std::string message;  // why not converged, or a summary
    double time_ms = 0.0;
};

// Not converged only because the scan leaves some direction undetermined: otherwise a good fit,
// and (remapped) usable in the determined directions (`--allow-degenerate`).
bool only_degenerate(const AlignResult& r);

struct ReferenceModel;  // align.cpp: the downsampled points, their tree and covariances, NDT maps

// The reference as one method aligns to it, prepared once (the downsampled cloud, its kd-tree
// and covariances; for ndt and pf the NDT maps too) and shared by every scan aligned to it, as
// `sequence --align` and `bench --align` do. Copies share the (immutable) model.
struct PreparedReference {
    Method method = Method::Icp;
    AlignConfig config;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // the reference cloud's
    std::shared_ptr<const ReferenceModel> model;
};

// Errors: an invalid config or a reference without finite points.
Expected<PreparedReference> prepare_reference(const PointCloud& reference,
                                              Method method,
                                              const AlignConfig& cfg,
                                              const RunContext& ctx);

// The pose that maps `scan` (world coordinates) onto the reference, starting from `initial`.
// Errors are bad input only (a scan without finite points, an unprepared reference); failing to
// converge is a result with converged = false and the reason in message.
Expected<AlignResult> align(const PreparedReference& reference,
                            const PointCloud& scan,
                            const Eigen::Isometry3d& initial,
                            const RunContext& ctx);

// One-shot: prepare_reference, then align (the same result, bit for bit).
Expected<AlignResult> align(const PointCloud& reference,
                            const PointCloud& scan,
                            const Eigen::Isometry3d& initial,
                            Method method,
                            const AlignConfig& cfg,
                            const RunContext& ctx);

}  // namespace mapdiff::align
