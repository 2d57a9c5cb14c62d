#include "mapdiff/methods/online.hpp"

#include <algorithm>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/core/voxel.hpp"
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
        crop_ = d->crop();
    }
    if (detector.name() == "occupancy")
        for (const ParamInfo& p : detector.parameters())
            if (p.key == "resolution_m") presence_voxel_m_ = std::stod(p.value);
}

Expected<void> OnlineDetector::build(const PointCloud& reference, const RunContext& ctx) {
    presence_ = {};
    model_.reset();
    class_model_.reset();
    votes_.reset();
    if (voting_) {
        // The voting path runs ndt-class's stages itself, on the NDT map of the same config,
        // and leaves the platform out as MethodDetector does.
        reference_platform_ = reference_platform(reference, crop_);
        auto built = reference_platform_.points.empty()
                         ? ndt_class::build(reference, class_config_, ctx)
                         : ndt_class::build(without_platform(reference, reference_platform_.points),
                                            class_config_, ctx);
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
    presence_ = {};
    model_.reset();
    auto built = detector_.build_from_scans(reference_scans, ctx);
    if (!built) return built.error();
    model_ = *built;
    return {};
}

Expected<void> OnlineDetector::use(std::shared_ptr<const Model> model) {
    if (voting_)
        return make_error(
            "ndt-class with voting builds from the reference cloud, not a model file");
    if (!model) return make_error("online detector: no model given");
    class_model_.reset();
    votes_.reset();
    presence_ = {};
    model_ = std::move(model);
    return {};
}

Expected<ChangeResult> OnlineDetector::detect(const PointCloud& aligned, const RunContext& ctx) {
    if (!model_ && !class_model_) return make_error("online detector: no model built");
    if (!voting_) {
        auto r = detector_.detect(*model_, aligned, ctx);
        if (r && track_presence_ && presence_voxel_m_)
            note_presence(presence_, *r, aligned.points, *presence_voxel_m_);
        return r;
    }
    Stopwatch clock;
    const Platform platform = scan_platform(aligned, crop_);
    auto changes =
        platform.points.empty()
            ? ndt_class::compare(*class_model_, aligned, class_config_)
            : ndt_class::compare(*class_model_, without_platform(aligned, platform.points),
                                 class_config_);
    if (!changes) return changes.error();
    ndt_class::vote(*votes_, *class_model_, *changes);
    ChangeResult r = ndt_class::to_result(*class_model_, *changes, class_config_, &*votes_);
    clear_platform(r, platform, reference_platform_, crop_.min_range_m);
    r.timings.push_back({"compare_and_vote", clock.ms()});
    return r;
}

void SequenceChangeMap::add(const PointCloud& aligned,
                            const ChangeResult& result,
                            std::uint32_t scan) {
    if (voting()) return;
    for (std::size_t i = 0; i < aligned.size(); ++i)
        if (result.scan_change[i]) {
            points_.push_back(aligned.points[i]);
            scores_.push_back(result.scan_score[i]);
            scan_ids_.push_back(scan);
        }
}

namespace {

template <class T>
void fill(PointCloud& cloud, const std::string& name, const std::vector<T>& values) {
    auto dst = cloud.add_field(name, scalar_type_of<T>()).template as<T>();
    std::copy(values.begin(), values.end(), dst.begin());
}

}  // namespace

PointCloud SequenceChangeMap::point_cloud() const {
    PointCloud out;
    out.origin = origin_;
    out.points = points_;
    out.width = static_cast<std::uint32_t>(points_.size());
    fill(out, "change", std::vector<std::uint8_t>(points_.size(), 1));
    fill(out, "score", scores_);
    fill(out, "scan", scan_ids_);
    return out;
}

PointCloud SequenceChangeMap::vote_cloud() const {
    const ndt_class::VoteGrid& votes = *online_.votes();
    VoxelMap<std::pair<float, float>> merged(votes.appeared.voxel_size_m());
    for (std::size_t i = 0; i < votes.appeared.size(); ++i)
        merged[votes.appeared.keys()[i]].first = votes.appeared.cells()[i];
    for (std::size_t i = 0; i < votes.gone.size(); ++i)
        merged[votes.gone.keys()[i]].second = votes.gone.cells()[i];
    PointCloud out;
    out.origin = origin_;
    const auto s = static_cast<float>(merged.voxel_size_m());
    const auto t = static_cast<float>(online_.class_config().vote_threshold);
    std::vector<float> v_new, v_gone;
    std::vector<std::uint8_t> change, gone;
    for (std::size_t i = 0; i < merged.size(); ++i) {
        const auto [a, g] = merged.cells()[i];
        out.points.push_back(voxel_center(merged.keys()[i], s));
        v_new.push_back(a);
        v_gone.push_back(g);
        change.push_back(a >= t || g >= t);
        gone.push_back(g >= t);
    }
    out.width = static_cast<std::uint32_t>(out.points.size());
    fill(out, "change", change);
    fill(out, "votes_new", v_new);
    fill(out, "votes_gone", v_gone);
    fill(out, "gone", gone);
    return out;
}

}  // namespace mapdiff
