#include "change_tracker.hpp"

#include <cstdio>

#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_forest.hpp"

namespace mapdiff {

const char* status_name(change_map::Status s) {
    switch (s) {
        case change_map::Status::Support:
            return "support";
        case change_map::Status::Fringe:
            return "fringe";
        default:
            return "candidate";
    }
}

bool is_confirmed(const change_map::Cluster& c) {
    return c.status != change_map::Status::Candidate;
}

Expected<MappingDefaults> mapping_defaults(const Detector& detector) {
    if (detector.name() != "occupancy") return MappingDefaults{};
    occupancy::Config c;
    for (const ParamInfo& p : detector.parameters()) {
        if (p.key == "classifier") c.classifier = p.value;
        if (p.key == "forest_model") c.forest_model = p.value;
    }
    if (c.classifier != "forest") return MappingDefaults{};
    auto forest = occupancy::Forest::load(occupancy::forest_model_path(c));
    if (!forest) return forest.error();
    return MappingDefaults{forest->evidence_min, forest->max_seen_in_place};
}

Expected<change_map::Config> mapping_config(const Detector& detector,
                                            int n_overlap,
                                            double evidence_min,
                                            double max_seen_in_place,
                                            int retire_after_scans) {
    change_map::Config m;
    m.n_overlap = n_overlap;
    m.retire_after_scans = retire_after_scans;
    m.evidence_min = evidence_min;
    m.max_seen_in_place = max_seen_in_place;
    if (evidence_min < 0 || max_seen_in_place < 0) {
        auto defaults = mapping_defaults(detector);
        if (!defaults) return defaults.error();
        if (evidence_min < 0) m.evidence_min = defaults->evidence_min;
        if (max_seen_in_place < 0) m.max_seen_in_place = defaults->max_seen_in_place;
    }
    if (std::string bad = change_map::validate(m); !bad.empty()) return make_error(bad);
    return m;
}

std::vector<change_map::Confirmation> ChangeTracker::add(const ChangeResult& result,
                                                         const PointCloud& aligned) {
    std::vector<std::size_t> taken;
    const std::vector<change_map::Observation> obs =
        change_map::observations_from_clusters(result.clusters, origin_, &taken);
    const std::size_t before = map_.clusters.size();
    auto confirmations = change_map::update(map_, obs, config_);
    for (const std::size_t i : map_.retired_now) {
        members_[i] = {};
        member_indices_[i] = {};
    }
    if (reference_.empty() && !result.reference_points.empty())
        reference_ = result.reference_points;
    // The same shared centres as before: indices suffice (a result's own copy is not shared).
    const bool shared = !reference_.empty() && result.reference_points.data() == reference_.data();
    for (std::size_t j = before; j < map_.clusters.size(); ++j) {
        const Cluster& c = result.clusters[taken[map_.clusters[j].index_in_scan]];
        std::vector<Eigen::Vector3f> pts;
        std::vector<std::uint32_t> idx;
        if (!c.appeared && shared) {
            idx = c.members;
        } else {
            pts.reserve(c.members.size());
            for (std::uint32_t m : c.members)
                pts.push_back(c.appeared ? aligned.points[m] : result.reference_points[m]);
        }
        members_.push_back(std::move(pts));
        member_indices_.push_back(std::move(idx));
    }
    return confirmations;
}

std::size_t ChangeTracker::member_points() const {
    std::size_t n = 0;
    for (const auto& m : members_) n += m.size();
    return n;
}

std::size_t ChangeTracker::member_indices() const {
    std::size_t n = 0;
    for (const auto& m : member_indices_) n += m.size();
    return n;
}

std::string ChangeTracker::describe(const change_map::Confirmation& c, std::size_t now) const {
    const change_map::Cluster& k = map_.clusters[c.cluster];
    const change_map::Box& b = k.observation.box;
    char line[320];
    std::snprintf(line, sizeof line,
                  "scan %zu: %s change confirmed (%s, cluster %zu of scan %zu): box [%.2f %.2f "
                  "%.2f]..[%.2f %.2f %.2f] m, %u points, score %.3f",
                  now,
                  k.observation.kind == change_map::Kind::Appearing ? "appearing" : "disappearing",
                  status_name(c.status), c.cluster, c.scan, b.min.x(), b.min.y(), b.min.z(),
                  b.max.x(), b.max.y(), b.max.z(), k.observation.point_count, k.observation.score);
    return line;
}

std::size_t ChangeTracker::confirmed() const {
    std::size_t n = 0;
    for (const auto& c : map_.clusters) n += is_confirmed(c);
    return n;
}

PointCloud ChangeTracker::cloud() const {
    PointCloud out;
    out.origin = origin_;
    std::vector<std::uint8_t> gone;
    std::vector<std::uint32_t> scan, cluster;
    for (std::size_t i = 0; i < map_.clusters.size(); ++i) {
        const change_map::Cluster& c = map_.clusters[i];
        if (!is_confirmed(c)) continue;
        auto put_point = [&](const Eigen::Vector3f& p) {
            out.points.push_back(p);
            gone.push_back(c.observation.kind == change_map::Kind::Disappearing);
            scan.push_back(static_cast<std::uint32_t>(c.scan));
            cluster.push_back(static_cast<std::uint32_t>(i));
        };
        for (const Eigen::Vector3f& p : members_[i]) put_point(p);
        for (const std::uint32_t m : member_indices_[i]) put_point(reference_[m]);
    }
    out.width = static_cast<std::uint32_t>(out.points.size());
    auto put = [&](const std::string& name, const auto& values) {
        using T = typename std::decay_t<decltype(values)>::value_type;
        auto dst = out.add_field(name, scalar_type_of<T>()).template as<T>();
        std::copy(values.begin(), values.end(), dst.begin());
    };
    put("change", std::vector<std::uint8_t>(out.points.size(), 1));
    put("gone", gone);
    put("scan", scan);
    put("cluster", cluster);
    return out;
}

}  // namespace mapdiff
