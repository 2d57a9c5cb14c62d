#include "mapdiff/methods/occupancy_clusters.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "mapdiff/methods/occupancy_features.hpp"

namespace mapdiff::occupancy {

Expected<Rule> parse_rule(const std::string& name) {
    if (name == "none") return Rule::None;
    if (name == "min") return Rule::Min;
    if (name == "max") return Rule::Max;
    if (name == "median") return Rule::Median;
    if (name == "forest") return Rule::Forest;
    return make_error("classifier must be none, min, max, median or forest, not '" + name + "'");
}

namespace {

// The first i >= from with flag[i] != 0, else flag.size(). Candidates are a few in a thousand
// of the map's voxels, so it skips zeros eight at a time.
std::size_t next_candidate(std::span<const std::uint8_t> flag, std::size_t from) {
    std::size_t i = from;
    for (; i + 8 <= flag.size(); i += 8) {
        std::uint64_t word;
        std::memcpy(&word, flag.data() + i, sizeof word);
        if (word != 0) break;
    }
    for (; i < flag.size(); ++i)
        if (flag[i]) return i;
    return flag.size();
}

}  // namespace

Expected<std::vector<Cluster>> cluster_candidates(std::span<const Eigen::Vector3f> points,
                                                  std::span<const float> d2,
                                                  std::span<const std::uint8_t> candidate,
                                                  const Eigen::Vector3f& sensor,
                                                  bool appearing,
                                                  const hdbscan::Config& config) {
    std::vector<Eigen::Vector3f> xyz;
    std::vector<std::uint32_t> index;
    for (std::size_t i = next_candidate(candidate, 0); i < points.size();
         i = next_candidate(candidate, i + 1))
        if (points[i].allFinite() && std::isfinite(d2[i])) {
            xyz.push_back(points[i]);
            index.push_back(static_cast<std::uint32_t>(i));
        }
    std::vector<Cluster> out;
    // Fewer candidates than a cluster needs: nothing to group (HDBSCAN would call it all noise).
    if (xyz.size() < static_cast<std::size_t>(std::max(config.min_cluster_size, 2))) return out;
    auto found = hdbscan::cluster(xyz, config);
    if (!found) return found.error();
    out.resize(static_cast<std::size_t>(found->cluster_count));
    for (std::size_t k = 0; k < xyz.size(); ++k) {
        const std::int32_t l = found->labels[k];
        if (l >= 0) out[static_cast<std::size_t>(l)].members.push_back(index[k]);
    }
    std::vector<Eigen::Vector3f> p;
    std::vector<float> d;
    for (Cluster& c : out) {
        p.clear();
        d.clear();
        for (std::uint32_t i : c.members) {
            p.push_back(points[i]);
            d.push_back(d2[i]);
        }
        c.appeared = appearing;
        c.num_points = static_cast<std::uint32_t>(c.members.size());
        c.box_min = p.front();
        c.box_max = p.front();
        for (const Eigen::Vector3f& q : p) {
            c.box_min = c.box_min.cwiseMin(q);
            c.box_max = c.box_max.cwiseMax(q);
        }
        const auto f = cluster_features(p, d, sensor, appearing);
        c.features.assign(f.begin(), f.end());
    }
    return out;
}

float rule_statistic(const Cluster& c, Rule rule) {
    switch (rule) {
        case Rule::Min:
            return c.features[2];
        case Rule::Max:
            return c.features[3];
        case Rule::Median:
            return c.features[5];
        default:
            return 0.0f;
    }
}

Expected<void> classify(std::vector<Cluster>& clusters,
                        Rule rule,
                        double classify_threshold,
                        const Forest* forest) {
    if (clusters.empty()) return {};
    if (rule == Rule::None) {
        for (Cluster& c : clusters) {
            c.score = 1.0f;
            c.dynamic = true;
        }
        return {};
    }
    if (rule == Rule::Forest) {
        if (!forest) return make_error("classifier forest: no model loaded");
        std::vector<float> x;
        x.reserve(clusters.size() * kFeatureCount);
        for (const Cluster& c : clusters) x.insert(x.end(), c.features.begin(), c.features.end());
        auto scores = forest->predict(x, kFeatureCount);
        if (!scores) return scores.error();
        for (std::size_t k = 0; k < clusters.size(); ++k) {
            clusters[k].score = (*scores)[k];
            clusters[k].dynamic = (*scores)[k] >= forest->threshold;
        }
        return {};
    }
    const auto t = static_cast<float>(classify_threshold);
    for (Cluster& c : clusters) {
        const float s = rule_statistic(c, rule);
        c.score = s + t > 0 ? s / (s + t) : 0.0f;
        c.dynamic = s > t;
    }
    return {};
}

}  // namespace mapdiff::occupancy
