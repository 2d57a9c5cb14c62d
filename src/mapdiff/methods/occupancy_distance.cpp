#include "mapdiff/methods/occupancy_distance.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff::occupancy {

Eigen::Vector3f to_spherical(const Eigen::Vector3f& p, const Eigen::Vector3f& sensor) {
    const Eigen::Vector3f d = p - sensor;
    const float horizontal = std::hypot(d.x(), d.y());
    return {d.norm(), std::atan2(d.y(), d.x()), std::atan2(d.z(), horizontal)};
}

Eigen::Vector3f whiten(const Eigen::Vector3f& s, const SphericalNoise& n) {
    return {s.x() / static_cast<float>(n.sigma_range_m),
            s.y() * std::cos(s.z()) / static_cast<float>(n.sigma_azimuth_rad),
            s.z() / static_cast<float>(n.sigma_elevation_rad)};
}

float corrected_distance_sq(const Eigen::Vector3f& diff,
                            float range_m,
                            float half_voxel_m,
                            const SphericalNoise& n) {
    const float length_sq = diff.squaredNorm();
    if (half_voxel_m <= 0.0f || length_sq == 0.0f) return length_sq;
    const float length = std::sqrt(length_sq);
    const float angular = half_voxel_m / std::max(range_m, half_voxel_m);
    // p_corr, whitened: the voxel's half extent along range, azimuth and elevation.
    const Eigen::Vector3f corr(half_voxel_m / static_cast<float>(n.sigma_range_m),
                               angular / static_cast<float>(n.sigma_azimuth_rad),
                               angular / static_cast<float>(n.sigma_elevation_rad));
    const float h = diff.cwiseAbs().dot(corr) / length;  // centre to boundary along diff
    const float left = std::max(0.0f, length - h);
    return left * left;
}

namespace {

// Relative and absolute slack on the search's lower bounds, so that float rounding in a bound can
// never prune a point whose computed distance would have made the k nearest.
constexpr float kBoundSlack = 1e-5f;
constexpr float kCellSlack = 1e-4f;  // in cells
constexpr float kPointsPerCell = 48;

// The squared distance as nanoflann's L2_Simple_Adaptor sums it (query minus point, by axis).
float distance_sq(const Eigen::Vector3f& q, const Eigen::Vector3f& p) {
    float result = 0.0f;
    for (int i = 0; i < 3; ++i) {
        const float diff = q[i] - p[i];
        result += diff * diff;
    }
    return result;
}

// Keeps the k smallest, closest first; on equal distances the one found first.
void offer(std::vector<SphericalNeighbor>& out, std::size_t k, std::uint32_t index, float d) {
    if (out.size() == k && !(d < out.back().distance_sq)) return;
    auto at = std::upper_bound(out.begin(), out.end(), d, [](float v, const SphericalNeighbor& n) {
        return v < n.distance_sq;
    });
    out.insert(at, {index, d});
    if (out.size() > k) out.pop_back();
}

float worst(const std::vector<SphericalNeighbor>& out, std::size_t k) {
    return out.size() < k ? std::numeric_limits<float>::infinity() : out.back().distance_sq;
}

// Whitened points of `points`, each followed by its shifted copy when it lies within `margin`
// of the azimuth seam, non-finite ones left out. Parallel; the order is the input's.
std::vector<Eigen::Vector3f> whiten_all(std::span<const Eigen::Vector3f> points,
                                        const Eigen::Vector3f& sensor,
                                        const SphericalNoise& noise,
                                        float margin,
                                        int threads) {
    const auto pi = static_cast<float>(std::numbers::pi);
    const std::size_t n = points.size();
    std::vector<Eigen::Vector3f> main(n), shifted(n);
    std::vector<std::uint8_t> count(n, 0);
    parallel_for_chunks(
        n, threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t i = begin; i < end; ++i) {
                if (!is_finite(points[i])) continue;
                const Eigen::Vector3f s = to_spherical(points[i], sensor);
                main[i] = whiten(s, noise);
                count[i] = 1;
                if (s.y() > pi - margin) {
                    shifted[i] = whiten({s.x(), s.y() - 2 * pi, s.z()}, noise);
                    count[i] = 2;
                } else if (s.y() < -pi + margin) {
                    shifted[i] = whiten({s.x(), s.y() + 2 * pi, s.z()}, noise);
                    count[i] = 2;
                }
            }
        },
        4096);
    std::vector<Eigen::Vector3f> out;
    out.reserve(n + n / 4);
    for (std::size_t i = 0; i < n; ++i) {
        if (count[i] >= 1) out.push_back(main[i]);
        if (count[i] == 2) out.push_back(shifted[i]);
    }
    return out;
}

}  // namespace

SphericalIndex::SphericalIndex(std::span<const Eigen::Vector3f> points,
                               const Eigen::Vector3f& sensor,
                               const SphericalNoise& noise,
                               double seam_margin_rad,
                               int threads) {
    const std::vector<Eigen::Vector3f> all =
        whiten_all(points, sensor, noise, static_cast<float>(seam_margin_rad), threads);
    const std::size_t n = all.size();
    if (n == 0) return;
    // The grid: about kPointsPerCell points a cell were they spread evenly (a cell is searched
    // by range, so a full one costs a binary search), at most 4 n + 64 cells.
    float lo_u = all[0].y(), hi_u = lo_u, lo_e = all[0].z(), hi_e = lo_e;
    for (const Eigen::Vector3f& w : all) {
        lo_u = std::min(lo_u, w.y());
        hi_u = std::max(hi_u, w.y());
        lo_e = std::min(lo_e, w.z());
        hi_e = std::max(hi_e, w.z());
    }
    const float extent_u = std::max(hi_u - lo_u, 1e-3f), extent_e = std::max(hi_e - lo_e, 1e-3f);
    const auto cap = static_cast<float>(4 * n + 64);
    float cell =
        std::sqrt(extent_u * extent_e / std::max(1.0f, static_cast<float>(n) / kPointsPerCell));
    cell = std::max({cell, extent_u / cap, extent_e / cap});
    Grid& g = grid_;
    g.lo_u = lo_u;
    g.lo_e = lo_e;
    g.cell = cell;
    g.inv_cell = 1.0f / cell;
    g.nu = static_cast<std::int32_t>(extent_u * g.inv_cell) + 1;
    g.ne = static_cast<std::int32_t>(extent_e * g.inv_cell) + 1;
    const auto cells = static_cast<std::size_t>(g.nu) * static_cast<std::size_t>(g.ne);
    auto cell_of = [&](const Eigen::Vector3f& w) {
        const auto iu =
            std::min(g.nu - 1, static_cast<std::int32_t>((w.y() - g.lo_u) * g.inv_cell));
        const auto ie =
            std::min(g.ne - 1, static_cast<std::int32_t>((w.z() - g.lo_e) * g.inv_cell));
        return static_cast<std::size_t>(ie) * static_cast<std::size_t>(g.nu) +
               static_cast<std::size_t>(iu);
    };
    // Counting sort by cell, then each cell by range (ties in input order).
    g.start.assign(cells + 1, 0);
    std::vector<std::uint32_t> cell_index(n);
    for (std::size_t i = 0; i < n; ++i) {
        cell_index[i] = static_cast<std::uint32_t>(cell_of(all[i]));
        ++g.start[cell_index[i] + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) g.start[c + 1] += g.start[c];
    std::vector<std::uint32_t> order(n), fill(g.start.begin(), g.start.end() - 1);
    for (std::size_t i = 0; i < n; ++i)
        order[fill[cell_index[i]]++] = static_cast<std::uint32_t>(i);
    parallel_for_chunks(
        cells, threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t c = begin; c < end; ++c)
                std::sort(order.begin() + g.start[c], order.begin() + g.start[c + 1],
                          [&](std::uint32_t a, std::uint32_t b) {
                              return all[a].x() != all[b].x() ? all[a].x() < all[b].x() : a < b;
                          });
        },
        4096);
    whitened_.resize(n);
    for (std::size_t i = 0; i < n; ++i) whitened_[i] = all[order[i]];
}

void SphericalIndex::search_cell(std::int32_t iu,
                                 std::int32_t ie,
                                 const Eigen::Vector3f& q,
                                 std::size_t k,
                                 std::vector<SphericalNeighbor>& out) const {
    const Grid& g = grid_;
    const std::size_t c = static_cast<std::size_t>(ie) * static_cast<std::size_t>(g.nu) +
                          static_cast<std::size_t>(iu);
    const std::uint32_t begin = g.start[c], end = g.start[c + 1];
    if (begin == end) return;
    // The query's distance to the cell in (u, e), less the slack.
    const float slack = kCellSlack * g.cell;
    const float u0 = g.lo_u + static_cast<float>(iu) * g.cell;
    const float e0 = g.lo_e + static_cast<float>(ie) * g.cell;
    const float gu = std::max({0.0f, u0 - q.y() - slack, q.y() - (u0 + g.cell) - slack});
    const float ge = std::max({0.0f, e0 - q.z() - slack, q.z() - (e0 + g.cell) - slack});
    const float gap_sq = gu * gu + ge * ge;
    if (gap_sq * (1 - kBoundSlack) >= worst(out, k)) return;
    // From the query's range outwards, while the range difference alone cannot exceed the k-th.
    const auto first = whitened_.begin() + begin, last = whitened_.begin() + end;
    const auto mid = static_cast<std::uint32_t>(
        std::lower_bound(first, last, q.x(),
                         [](const Eigen::Vector3f& w, float r) { return w.x() < r; }) -
        whitened_.begin());
    for (std::uint32_t i = mid; i < end; ++i) {
        const float dr = whitened_[i].x() - q.x();
        if ((dr * dr + gap_sq) * (1 - kBoundSlack) >= worst(out, k)) break;
        offer(out, k, i, distance_sq(q, whitened_[i]));
    }
    for (std::uint32_t i = mid; i-- > begin;) {
        const float dr = q.x() - whitened_[i].x();
        if ((dr * dr + gap_sq) * (1 - kBoundSlack) >= worst(out, k)) break;
        offer(out, k, i, distance_sq(q, whitened_[i]));
    }
}

void SphericalIndex::knn(const Eigen::Vector3f& q,
                         std::size_t k,
                         std::vector<SphericalNeighbor>& out) const {
    out.clear();
    if (whitened_.empty() || k == 0) return;
    k = std::min(k, whitened_.size());
    const Grid& g = grid_;
    // The query's cell (possibly outside the grid) and its distance to that cell's sides.
    const float fu = std::clamp((q.y() - g.lo_u) * g.inv_cell, -1e7f, 1e7f);
    const float fe = std::clamp((q.z() - g.lo_e) * g.inv_cell, -1e7f, 1e7f);
    const std::int32_t qu = floor_to_int(fu), qe = floor_to_int(fe);
    const float inner =
        std::max(0.0f, std::min({fu - static_cast<float>(qu), static_cast<float>(qu + 1) - fu,
                                 fe - static_cast<float>(qe), static_cast<float>(qe + 1) - fe}) -
                           kCellSlack);
    const std::int32_t first_ring = std::max({0, -qu, qu - (g.nu - 1), -qe, qe - (g.ne - 1)});
    const std::int32_t last_ring = std::max({qu, g.nu - 1 - qu, qe, g.ne - 1 - qe});
    for (std::int32_t ring = first_ring; ring <= last_ring; ++ring) {
        if (ring > 0) {
            // Every cell of this ring and beyond is at least this far from the query.
            const float bound = (static_cast<float>(ring - 1) + inner) * g.cell;
            if (bound * bound * (1 - kBoundSlack) >= worst(out, k)) break;
        }
        const std::int32_t u_lo = std::max(qu - ring, 0), u_hi = std::min(qu + ring, g.nu - 1);
        const std::int32_t e_lo = std::max(qe - ring, 0), e_hi = std::min(qe + ring, g.ne - 1);
        for (std::int32_t ie = e_lo; ie <= e_hi; ++ie) {
            const bool edge_row = ie == qe - ring || ie == qe + ring;
            if (edge_row) {
                for (std::int32_t iu = u_lo; iu <= u_hi; ++iu) search_cell(iu, ie, q, k, out);
                continue;
            }
            if (qu - ring >= 0 && qu - ring < g.nu) search_cell(qu - ring, ie, q, k, out);
            if (qu + ring >= 0 && qu + ring < g.nu) search_cell(qu + ring, ie, q, k, out);
        }
    }
}

std::vector<float> distances(const SphericalIndex& set,
                             std::span<const Eigen::Vector3f> queries,
                             std::span<const std::uint8_t> observed,
                             const Eigen::Vector3f& sensor,
                             const DistanceConfig& config,
                             int threads) {
    std::vector<float> out(queries.size(), 0.0f);
    const auto k = static_cast<std::size_t>(std::max(1, config.k));
    parallel_for_chunks(
        queries.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            std::vector<SphericalNeighbor> neighbours;
            neighbours.reserve(k + 1);
            for (std::size_t i = begin; i < end; ++i) {
                if (!is_finite(queries[i])) {
                    out[i] = std::numeric_limits<float>::quiet_NaN();
                    continue;
                }
                if (!observed.empty() && !observed[i]) continue;  // Algorithm 1: no change
                const Eigen::Vector3f s = to_spherical(queries[i], sensor);
                const Eigen::Vector3f w = whiten(s, config.noise);
                set.knn(w, k, neighbours);
                float best = neighbours.empty() ? config.empty_score
                                                : std::numeric_limits<float>::infinity();
                for (const SphericalNeighbor& nb : neighbours)
                    best = std::min(best, corrected_distance_sq(w - set.whitened(nb.index), s.x(),
                                                                config.half_voxel_m, config.noise));
                out[i] = best;
            }
        },
        256);
    return out;
}

}  // namespace mapdiff::occupancy
