#include "align_options.hpp"

#include "common.hpp"
#include "mapdiff/align/params.hpp"

namespace mapdiff::cli {

align::AlignConfig align_config(const Settings& settings) {
    auto cfg = align::configure_align(settings);
    if (!cfg) throw Failure(cfg.error().message);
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
    return {{"method", std::string(align::method_name(method))},
            {"converged", r.converged},
            {"message", r.message},
            {"fitness", r.fitness},
            {"rmse_m", r.rmse_m},
            {"inlier_ratio", r.inlier_ratio},
            {"iterations", r.iterations},
            {"time_ms", r.time_ms},
            {"pose_xyz_quat", {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}},
            {"matrix", matrix}};
}

}  // namespace mapdiff::cli
