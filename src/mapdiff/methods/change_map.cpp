#include "mapdiff/methods/change_map.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mapdiff::change_map {

namespace {

double volume(const Box& b) {
    const Eigen::Vector3d e = (b.max - b.min).cwiseMax(0.0);
    return e.x() * e.y() * e.z();
}

double intersection_volume(const Box& a, const Box& b) {
    const Eigen::Vector3d lo = a.min.cwiseMax(b.min);
    const Eigen::Vector3d hi = a.max.cwiseMin(b.max);
    if ((hi.array() <= lo.array()).any()) return 0.0;
    return volume(Box{lo, hi});
}

bool usable(const Observation& o, const Config& cfg) {
    return o.box.min.allFinite() && o.box.max.allFinite() &&
           (o.box.min.array() <= o.box.max.array()).all() && std::isfinite(o.score) &&
           o.score >= cfg.min_score &&
           !(o.kind == Kind::Disappearing && o.seen_in_place > cfg.max_seen_in_place);
}

// Equation 4 for cluster a against cluster b, given their intersection volume.
bool covers(const Cluster& a, double v_ab) {
    return a.volume > 0.0 && v_ab / a.volume > 1.0 - a.observation.score;
}

// Cluster a gets support from a cluster of `scan` with `score`. The clusters of one scan arrive
// together and scans in order, so a scan is counted once and its best score kept by comparing
// with the last one counted.
void add_support(Cluster& a, std::size_t scan, double score) {
    if (a.last_support_scan != scan) {
        a.last_support_scan = scan;
        a.last_support_score = score;
        ++a.supporting_scans;
        a.evidence += score;
    } else if (score > a.last_support_score) {
        a.evidence += score - a.last_support_score;
        a.last_support_score = score;
    }
}

}  // namespace

std::string validate(const Config& config) {
    if (config.n_overlap < 1) return "change_map: n_overlap must be at least 1";
    if (!(config.box_padding_m >= 0.0) || !std::isfinite(config.box_padding_m))
        return "change_map: box_padding_m must be finite and >= 0";
    if (!std::isfinite(config.min_score)) return "change_map: min_score must be finite";
    if (!(config.evidence_min >= 0.0) || !std::isfinite(config.evidence_min))
        return "change_map: evidence_min must be finite and >= 0";
    if (!(config.max_seen_in_place >= 0.0 && config.max_seen_in_place <= 1.0))
        return "change_map: max_seen_in_place must be in [0, 1]";
    if (config.retire_after_scans < 0) return "change_map: retire_after_scans must be >= 0";
    return "";
}

double overlap_ratio(const Box& a, const Box& b) {
    const double va = volume(a);
    return va > 0.0 ? intersection_volume(a, b) / va : 0.0;
}

std::vector<Observation> observations_from_labels(std::span<const Eigen::Vector3f> points,
                                                  std::span<const std::int32_t> labels,
                                                  std::int32_t cluster_count,
                                                  const Eigen::Vector3d& origin,
                                                  Kind kind) {
    const auto m = static_cast<std::size_t>(std::max(cluster_count, 0));
    std::vector<Observation> out(m);
    for (auto& o : out) {
        o.kind = kind;
        o.box.min = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
        o.box.max = -o.box.min;
    }
    const std::size_t n = std::min(points.size(), labels.size());
    for (std::size_t i = 0; i < n; ++i) {
        const auto l = labels[i];
        if (l < 0 || static_cast<std::size_t>(l) >= m || !points[i].allFinite()) continue;
        auto& o = out[static_cast<std::size_t>(l)];
        const Eigen::Vector3d p = origin + points[i].cast<double>();
        o.box.min = o.box.min.cwiseMin(p);
        o.box.max = o.box.max.cwiseMax(p);
        ++o.point_count;
    }
    for (auto& o : out)
        if (o.point_count == 0) o.box = Box{};
    return out;
}

std::vector<Observation> observations_from_clusters(std::span<const mapdiff::Cluster> clusters,
                                                    const Eigen::Vector3d& origin,
                                                    std::vector<std::size_t>* taken) {
    std::vector<Observation> out;
    if (taken) taken->clear();
    for (std::size_t k = 0; k < clusters.size(); ++k) {
        const mapdiff::Cluster& c = clusters[k];
        if (!c.dynamic) continue;
        Observation o;
        o.box = {origin + c.box_min.cast<double>(), origin + c.box_max.cast<double>()};
        o.kind = c.appeared ? Kind::Appearing : Kind::Disappearing;
        o.score = c.score;
        o.point_count = c.num_points;
        o.seen_in_place = c.seen_in_place;
        out.push_back(o);
        if (taken) taken->push_back(k);
    }
    return out;
}

namespace {

// One grid per kind: every cluster a query returns is of the query's kind.
BoxGrid& grid_of(ChangeMap& map, Kind kind) {
    return map.grid[kind == Kind::Appearing ? 0 : 1];
}

// Retiring (Config::retire_after_scans): the open candidates last seen more than `window` scans
// before `scan` are retired; the grids are rebuilt once they list more retired clusters than
// live ones, so a query's cost follows the live clusters.
void retire(ChangeMap& map, std::size_t scan, std::size_t window) {
    auto& cl = map.clusters;
    std::size_t kept = 0;
    for (const std::uint32_t i : map.open) {
        Cluster& c = cl[i];
        if (c.status != Status::Candidate) continue;  // a change: kept for good
        if (scan - c.last_seen_scan > window) {
            c.retired = true;
            map.retired_now.push_back(i);
        } else {
            map.open[kept++] = i;
        }
    }
    map.open.resize(kept);
    map.retired_in_grid += map.retired_now.size();
    map.retired_total += map.retired_now.size();
    const std::size_t live = cl.size() - map.retired_total;
    if (map.retired_in_grid < std::max<std::size_t>(1024, live)) return;
    for (BoxGrid& g : map.grid) g.clear();
    for (std::size_t i = 0; i < cl.size(); ++i)
        if (!cl[i].retired)
            grid_of(map, cl[i].observation.kind)
                .insert(static_cast<std::uint32_t>(i), cl[i].padded);
    map.retired_in_grid = 0;
}

}  // namespace

std::vector<Confirmation> update(ChangeMap& map,
                                 std::span<const Observation> observations,
                                 const Config& config) {
    const std::size_t scan = map.scans++;
    map.retired_now.clear();
    if (config.retire_after_scans > 0)
        retire(map, scan, static_cast<std::size_t>(config.retire_after_scans));
    const std::size_t first_new = map.clusters.size();
    const Eigen::Vector3d pad = Eigen::Vector3d::Constant(std::max(config.box_padding_m, 0.0));
    for (std::size_t k = 0; k < observations.size(); ++k) {
        const Observation& o = observations[k];
        if (!usable(o, config)) continue;
        Cluster c;
        c.observation = o;
        c.observation.score = std::clamp(o.score, 0.0, 1.0);
        c.evidence = c.observation.score;
        c.padded = Box{o.box.min - pad, o.box.max + pad};
        c.volume = volume(c.padded);
        c.scan = scan;
        c.index_in_scan = k;
        c.last_seen_scan = scan;
        map.clusters.push_back(c);
    }
    auto& cl = map.clusters;
    const std::size_t n = cl.size();
    const auto required = static_cast<std::uint32_t>(std::max(config.n_overlap, 1));

    // Supports between this scan's clusters and every earlier one near it, both ways, in the
    // order of a scan over all earlier clusters (ascending ids), so the sums are the same. Earlier
    // clusters are in scan order, so counting a scan once needs only the last one counted.
    std::vector<std::size_t> touched;  // clusters given a support now
    std::vector<std::uint32_t> near;
    for (std::size_t j = first_new; j < n; ++j) {
        Cluster& cj = cl[j];
        grid_of(map, cj.observation.kind).query(cj.padded, near);  // earlier clusters only
        for (const std::uint32_t i : near) {
            Cluster& ci = cl[i];
            if (ci.retired) continue;
            const double v = intersection_volume(ci.padded, cj.padded);
            if (v <= 0.0) continue;
            ci.last_seen_scan = scan;
            if (covers(ci, v)) {
                add_support(ci, scan, cj.observation.score);
                touched.push_back(i);
            }
            if (covers(cj, v)) {
                add_support(cj, ci.scan, ci.observation.score);
                touched.push_back(j);
            }
        }
    }
    for (std::size_t j = first_new; j < n; ++j) {
        grid_of(map, cl[j].observation.kind).insert(static_cast<std::uint32_t>(j), cl[j].padded);
        if (config.retire_after_scans > 0) map.open.push_back(static_cast<std::uint32_t>(j));
    }

    // Only a cluster given a support can newly pass the rule, unless the rule itself changed.
    if (required != map.last_required || config.evidence_min != map.last_evidence_min) {
        touched.resize(n);
        for (std::size_t i = 0; i < n; ++i) touched[i] = i;
        map.last_required = required;
        map.last_evidence_min = config.evidence_min;
    } else {
        std::sort(touched.begin(), touched.end());
        touched.erase(std::unique(touched.begin(), touched.end()), touched.end());
    }
    std::vector<std::size_t> confirmed_now;
    std::vector<std::size_t> new_support;  // ascending
    for (const std::size_t i : touched) {
        if (cl[i].retired || cl[i].status == Status::Support || cl[i].supporting_scans < required ||
            cl[i].evidence < config.evidence_min)
            continue;
        if (cl[i].status == Status::Candidate) confirmed_now.push_back(i);
        cl[i].status = Status::Support;  // a fringe cluster seen often enough is upgraded
        new_support.push_back(i);
    }

    if (config.fringe) {
        // A candidate becomes a fringe once it covers one support cluster, whichever: so the
        // order of the tests does not matter, and only overlapping pairs need one.
        auto try_fringe = [&](std::size_t k, std::size_t s) {
            Cluster& ck = cl[k];
            if (k == s || ck.retired || ck.status != Status::Candidate) return false;
            if (!covers(ck, intersection_volume(ck.padded, cl[s].padded))) return false;
            ck.status = Status::Fringe;
            confirmed_now.push_back(k);
            return true;
        };
        // Every candidate against the new support clusters...
        for (const std::size_t s : new_support) {
            grid_of(map, cl[s].observation.kind).query(cl[s].padded, near);
            for (const std::uint32_t k : near) try_fringe(k, s);
        }
        // ...and this scan's candidates against the older ones.
        for (std::size_t k = first_new; k < n; ++k) {
            if (cl[k].status != Status::Candidate) continue;
            grid_of(map, cl[k].observation.kind).query(cl[k].padded, near);
            for (const std::uint32_t s : near)
                if (cl[s].status == Status::Support &&
                    !std::binary_search(new_support.begin(), new_support.end(), s) &&
                    try_fringe(k, s))
                    break;
        }
    }

    std::sort(confirmed_now.begin(), confirmed_now.end());
    std::vector<Confirmation> out;
    for (const std::size_t i : confirmed_now)
        out.push_back({i, cl[i].scan, cl[i].index_in_scan, cl[i].status});
    return out;
}

}  // namespace mapdiff::change_map
