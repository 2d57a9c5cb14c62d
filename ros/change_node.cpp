#include "change_node.hpp"

#include "mapdiff/align/params.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/octomap_io.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/registry.hpp"

namespace mapdiff::ros1 {

namespace {

// As the CLI's load_reference: an OctoMap comes with its free leaves for methods that use them.
Expected<PointCloud> read_reference(const std::string& path, const std::string& method) {
    const MethodEntry* entry = find_method(method);
    if (entry && entry->reads_free_space && io::is_octomap_path(path))
        return io::read_octomap(path, true);
    return io::read_cloud(path);
}

// The entries of `annotated` whose change field is 1.
PointCloud changed_only(const PointCloud& annotated) {
    const Field* change = annotated.field("change");
    if (!change) return {};
    std::vector<std::size_t> keep;
    const auto flags = change->as<std::uint8_t>();
    for (std::size_t i = 0; i < flags.size(); ++i)
        if (flags[i]) keep.push_back(i);
    return select(annotated, keep);
}

}  // namespace

Expected<std::unique_ptr<ChangeNode>> ChangeNode::create(const NodeConfig& config,
                                                         const RunContext& ctx) {
    std::unique_ptr<ChangeNode> node(new ChangeNode());
    node->ctx_ = ctx;
    node->ctx_.threads = config.threads;
    auto detector = make_detector(config.method, config.settings);
    if (!detector) return detector.error();
    node->detector_ = std::move(detector).value();
    node->online_ = std::make_unique<OnlineDetector>(*node->detector_);
    // Before the reference is read: a bad setting fails at once.
    auto tracking = mapping_config(*node->detector_, config.n_overlap, config.evidence,
                                   config.seen_in_place, config.retire_after_scans);
    if (!tracking) return tracking.error();
    node->online_->track_presence(tracking->max_seen_in_place < 1.0);
    if (config.reference_path.empty() == config.model_path.empty())
        return make_error("give one of reference (a cloud file) or model (a saved model)");
    if (config.align != "none" && !config.model_path.empty())
        return make_error("align needs a reference cloud, not a model file");
    if (!config.model_path.empty()) {
        auto model = node->detector_->load_model(config.model_path);
        if (!model) return model.error();
        node->origin_ = (*model)->origin;
        if (auto used = node->online_->use(*model); !used)
            return make_error(config.model_path + ": " + used.error().message);
    } else {
        auto reference = read_reference(config.reference_path, config.method);
        if (!reference) return reference.error();
        if (std::string p = check_input(*reference); !p.empty())
            return make_error(config.reference_path + ": " + p);
        node->origin_ = reference->origin;
        node->reference_size_ = reference->size();
        if (auto built = node->online_->build(*reference, node->ctx_); !built)
            return make_error(config.reference_path + ": " + built.error().message);
        node->reference_ = std::move(reference).value();
    }
    if (config.align != "none") {
        auto method = align::parse_method(config.align);
        if (!method) return method.error();
        auto cfg = align::configure_align(config.align_settings);
        if (!cfg) return cfg.error();
        auto prepared = align::prepare_reference(*node->reference_, *method, *cfg, node->ctx_);
        if (!prepared) return make_error(config.reference_path + ": " + prepared.error().message);
        node->aligner_.emplace(std::move(*prepared), config.align_sequence);
    }
    node->map_ = std::make_unique<SequenceChangeMap>(*node->online_, node->origin_);
    node->tracker_ = std::make_unique<ChangeTracker>(*tracking, node->origin_);
    return node;
}

Expected<NodeOutput> ChangeNode::process(const PointCloud& scan, const Eigen::Isometry3d& given) {
    if (std::string p = check_input(scan); !p.empty()) return make_error("scan: " + p);
    NodeOutput out;
    Eigen::Isometry3d pose = given;
    if (aligner_) {
        auto a = aligner_->next(scan, given, ctx_);
        if (!a) return a.error();
        pose = a->pose;
        out.alignment = std::move(*a);
    }
    PointCloud aligned = transform_to_origin(scan, pose, origin_);
    // A scan without a sensor pose was taken at its frame's origin (methods casting rays).
    if (!scan.sensor_pose) aligned.sensor_pose = pose;
    auto result = online_->detect(aligned, ctx_);
    if (!result) return result.error();
    // A model file does not know its reference's size: the result's own count stands in.
    const std::size_t m = reference_size_ ? reference_size_ : result->reference_change.size();
    if (std::string p = check_result(*result, m, scan.size()); !p.empty())
        return make_error(std::string(detector_->name()).append(" broke its contract: ").append(p));
    map_->add(aligned, *result, scans_);
    tracks_ = tracks_ || !result->clusters.empty();
    for (const auto& c : tracker_->add(*result, aligned))
        out.confirmed.push_back(tracker_->describe(c, scans_));
    ++scans_;
    out.appeared = annotate_scan(aligned, *result);
    out.changed = result->scan_changed_count();
    out.gone = result->reference_changed_count();
    if (reference_ || !result->reference_points.empty()) {
        PointCloud where;
        where.origin = origin_;
        out.disappeared =
            changed_only(annotate_reference(reference_ ? *reference_ : where, *result));
    }
    out.change_map = tracks_ ? tracker_->cloud() : map_->cloud();
    out.clusters = result->clusters;
    return out;
}

}  // namespace mapdiff::ros1
