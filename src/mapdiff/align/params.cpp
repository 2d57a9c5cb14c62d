#include "mapdiff/align/params.hpp"

namespace mapdiff::align {

const std::vector<Param<AlignConfig>>& align_params() {
    using C = AlignConfig;
    static const std::vector<Param<C>> table{
        {"voxel_size_m", &C::voxel_size_m, "m", "finest voxel of the scan and ICP reference"},
        {"levels", &C::levels, "", "coarse-to-fine levels (each coarser doubles sizes)"},
        {"max_iterations", &C::max_iterations, "", "iterations per level"},
        {"min_inlier_ratio", &C::min_inlier_ratio, "", "below it: not converged"},
        {"inlier_distance_m", &C::inlier_distance_m, "m", "fitness gate (0: 3 voxels)"},
        {"tolerance_m", &C::tolerance_m, "m", "converged when a step moves less"},
        {"tolerance_rad", &C::tolerance_rad, "rad", "... and turns less"},
        {"max_correspondence_m", &C::max_correspondence_m, "m", "ICP gate at the coarsest level"},
        {"min_correspondence_m", &C::min_correspondence_m, "m", "ICP gate floor (0: 2 voxels)"},
        {"kernel_scale_m", &C::kernel_scale_m, "m", "Geman-McClure scale (0: gate / 3)"},
        {"normal_neighbours", &C::normal_neighbours, "", "k of the point covariances"},
        {"covariance_voxel_m", &C::covariance_voxel_m, "m",
         "with fine_points: the covariances' neighbour cloud's voxel (0: every point)"},
        {"fine_points", &C::fine_points, "",
         "scan points of a last, full-resolution ICP level (0: none)"},
        {"fine_correspondence_m", &C::fine_correspondence_m, "m", "its gate"},
        {"fine_kernel_scale_m", &C::fine_kernel_scale_m, "m", "its Geman-McClure scale"},
        {"fine_residual_gate_m", &C::fine_residual_gate_m, "m",
         "its pairs need a point-to-plane residual below this (0: any)"},
        {"ndt_resolution_m", &C::ndt_resolution_m, "m", "finest NDT cell"},
        {"ndt_outlier_ratio", &C::ndt_outlier_ratio, "", "uniform share of the NDT mixture"},
        {"pf_particles", &C::pf_particles, "", "particle count"},
        {"pf_iterations", &C::pf_iterations, "", "particle filter iterations"},
        {"pf_range_xy_m", &C::pf_range_xy_m, "m", "initial spread in x and y (+-)"},
        {"pf_range_yaw_deg", &C::pf_range_yaw_deg, "deg", "initial spread in yaw (+-)"},
        {"pf_range_z_m", &C::pf_range_z_m, "m", "initial spread in z (+-)"},
        {"pf_range_tilt_deg", &C::pf_range_tilt_deg, "deg", "initial spread in roll, pitch"},
        {"pf_scan_points", &C::pf_scan_points, "", "scan points scored per particle"},
        {"seed", &C::seed, "", "random seed of the particle filter"},
        {"pf_refine", &C::pf_refine, "", "ndt or icp after the particle filter"},
        {"degenerate_min_information", &C::degenerate_min_information, "",
         "a pose direction with less normalised information is degenerate"},
        {"remap_degenerate", &C::remap_degenerate, "",
         "when degenerate, refine the determined directions only"},
    };
    return table;
}

Expected<AlignConfig> configure_align(const Settings& settings) {
    auto cfg = configure(align_params(), settings, "align");
    if (!cfg) return cfg.error();
    if (std::string p = validate(*cfg); !p.empty()) return make_error("align: " + p);
    return cfg;
}

}  // namespace mapdiff::align
