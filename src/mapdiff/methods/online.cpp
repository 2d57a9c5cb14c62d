#include "mapdiff/methods/online.hpp"

#include "mapdiff/core/transform.hpp"
#include "mapdiff/methods/ndt_traits.hpp"

namespace mapdiff {

PointCloud to_reference_frame(const PointCloud& scan,
                              const Eigen::Isometry3d& scan_pose,
                              const Eigen::Vector3d& reference_origin) {
    PointCloud moved = transform_to_origin(scan, scan_pose, reference_origin);
    if (!scan.sensor_pose) moved.sensor_pose = scan_pose;
    return moved;
}

OnlineDetector::OnlineDetector(const Detector& detector) : detector_(detector) {
    using ClassDetector = MethodDetector<ndt::ClassMethod>;
    if (const auto* d = dynamic_cast<const ClassDetector*>(&detector); d && d->config().voting) {
        voting_ = true;
        class_config_ = d->config();
    }
}

Expected<void> OnlineDetector::build(const PointCloud& reference, const RunContext& ctx) {
    model_.reset();
    class_model_.reset();
    votes_.reset();
    if (voting_) {
        // The voting path runs ndt-class's stages itself, on the NDT map of the same config.
        auto built = ndt_class::build(reference, class_config_, ctx);
        if (!built) return built.error();
        class_model_ = std::move(built).value();
        votes_.emplace(class_config_);
    } else {
        auto built = detector_.build(reference, ctx);
        if (!built) return built.error();
        model_ = *built;
    }
    return {};
}

Expected<void> OnlineDetector::build(const PointCloud& reference,
                                     std::span<const PointCloud> reference_scans,
                                     const RunContext& ctx) {
    if (voting_ || reference_scans.empty() || !detector_.builds_from_scans())
        return build(reference, ctx);
    model_.reset();
    auto built = detector_.build_from_scans(reference_scans, ctx);
    if (!built) return built.error();
    model_ = *built;
    return {};
}

Expected<ChangeResult> OnlineDetector::detect(const PointCloud& aligned, const RunContext& ctx) {
    if (!model_ && !class_model_) return make_error("online detector: no model built");
    if (!voting_) return detector_.detect(*model_, aligned, ctx);
    Stopwatch clock;
    auto changes = ndt_class::compare(*class_model_, aligned, class_config_);
    if (!changes) return changes.error();
    ndt_class::vote(*votes_, *class_model_, *changes);
    ChangeResult r = ndt_class::to_result(*class_model_, *changes, class_config_, &*votes_);
    r.timings.push_back({"compare_and_vote", clock.ms()});
    return r;
}

}  // namespace mapdiff
