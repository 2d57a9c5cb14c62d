#include "align_options.hpp"

#include <cmath>

#include "common.hpp"
#include "mapdiff/align/params.hpp"

namespace mapdiff::cli {

align::AlignConfig align_config(const Settings& settings) {
    auto cfg = align::configure_align(settings);
    if (!cfg) throw Failure(cfg.error().message);
    return *cfg;
}

PointCloud alignment_target(const PointCloud& reference) {
    const Field* occupied = reference.field("occupied");
    if (!occupied) return reference;
    std::vector<std::size_t> keep;
    for (std::size_t i = 0; i < reference.size(); ++i)
        if (occupied->get(i) != 0) keep.push_back(i);
    return select(reference, keep);
}

nlohmann::json pose_xyz_quat(const Eigen::Isometry3d& pose) {
    const Eigen::Quaterniond q(pose.linear());
    const Eigen::Vector3d t = pose.translation();
    return {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()};
}

nlohmann::json alignment_json(const align::AlignResult& r, align::Method method) {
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
            {"pose_xyz_quat", pose_xyz_quat(r.pose)},
            {"matrix", matrix}};
}

std::string alignment_refusal(const align::AlignResult& r,
                              bool allow_unconverged,
                              bool allow_degenerate,
                              const std::string& what) {
    if (r.converged || allow_unconverged) return {};
    // A degenerate result whose only fault is the degeneracy: its message names the weak
    // directions, and --allow-degenerate takes it.
    const bool only_degenerate = align::only_degenerate(r);
    if (only_degenerate && allow_degenerate) return {};
    std::string out = only_degenerate ? "the pose is not determined: " : "did not converge: ";
    out.append(r.message).append(" (");
    if (only_degenerate) out.append("--allow-degenerate or ");
    out.append("--allow-unconverged to ").append(what).append(")");
    return out;
}

}  // namespace mapdiff::cli
