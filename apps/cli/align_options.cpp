#include "align_options.hpp"

#include <cmath>

#include "common.hpp"

namespace mapdiff::cli {

const std::vector<Param<align::AlignConfig>>& align_params() {
    using C = align::AlignConfig;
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
        {"normal_neighbours", &C::normal_neighbours, "", "k of the reference normals"},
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

align::AlignConfig align_config(const Settings& settings) {
    auto cfg = configure(align_params(), settings, "align");
    if (!cfg) throw Failure(cfg.error().message);
    if (std::string p = align::validate(*cfg); !p.empty()) throw Failure("align: " + p);
    return *cfg;
}

nlohmann::json alignment_json(const align::AlignResult& r, align::Method method) {
    const Eigen::Quaterniond q(r.pose.linear());
    const Eigen::Vector3d t = r.pose.translation();
    nlohmann::json matrix = nlohmann::json::array();
    for (int i = 0; i < 4; ++i) {
        nlohmann::json row = nlohmann::json::array();
        for (int j = 0; j < 4; ++j) row.push_back(r.pose.matrix()(i, j));
        matrix.push_back(row);
    }
    const align::Constraint& c = r.constraint;
    nlohmann::json information = nlohmann::json::array();
    for (int i = 0; i < 6; ++i) information.push_back(c.information(i));
    const nlohmann::json constraint = {
        {"information", information},
        {"condition", std::isfinite(c.condition) ? nlohmann::json(c.condition) : nlohmann::json()},
        {"weak_directions", c.weak_directions},
        {"weak", c.weak},
        {"inliers", c.inliers}};
    return {{"method", std::string(align::method_name(method))},
            {"converged", r.converged},
            {"degenerate", r.degenerate},
            {"remapped", r.remapped},
            {"constraint", constraint},
            {"message", r.message},
            {"fitness", r.fitness},
            {"rmse_m", r.rmse_m},
            {"inlier_ratio", r.inlier_ratio},
            {"iterations", r.iterations},
            {"time_ms", r.time_ms},
            {"pose_xyz_quat", {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}},
            {"matrix", matrix}};
}

std::string alignment_refusal(const align::AlignResult& r,
                              bool allow_unconverged,
                              bool allow_degenerate,
                              const std::string& what) {
    if (r.converged || allow_unconverged) return {};
    // A degenerate result whose only fault is the degeneracy: its message names the weak
    // directions, and --allow-degenerate takes it.
    const bool only_degenerate = r.degenerate && r.message.starts_with("degenerate");
    if (only_degenerate && allow_degenerate) return {};
    std::string out = only_degenerate ? "the pose is not determined: " : "did not converge: ";
    out.append(r.message).append(" (");
    if (only_degenerate) out.append("--allow-degenerate or ");
    out.append("--allow-unconverged to ").append(what).append(")");
    return out;
}

}  // namespace mapdiff::cli
