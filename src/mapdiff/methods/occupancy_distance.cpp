#include "mapdiff/methods/occupancy_distance.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <utility>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"
#include "mapdiff/methods/occupancy_cull.hpp"
#include "mapdiff/methods/occupancy_knn.hpp"

namespace mapdiff::occupancy {

namespace {

using knn::before;
using knn::beyond;
using knn::distance_sq;

constexpr float kCellSlack = 1e-4f;  // in cells
// Points a cell were they spread evenly. On the goal case (bench_occupancy's BM_GoalDetect/1,
// callgrind, instructions per detect): 256 gives 1,934 M, 1,024 1,976 M; before the radix sort
// 128 gave 2,025 M and 256 1,980 M; the old 48, before the nearest-first rings too, 2,222 M.
// Big cells pay: a cell is searched from the query's range (first_not_below: an interpolated guess,
// then a bracketed binary search).
constexpr float kPointsPerCell = 256;

// The whitened point of spherical s (main) and, within `margin` of the azimuth seam, its copy
// shifted by -+2 pi (copy); returns how many (1 or 2). whiten's floats, its cosine computed once
// for both (the copy differs from main only in azimuth).
int whiten_with_copy(const Eigen::Vector3f& s,
                     const SphericalNoise& noise,
                     float margin,
                     Eigen::Vector3f& main,
                     Eigen::Vector3f& copy) {
    const auto pi = static_cast<float>(std::numbers::pi);
    const float cos_e = std::cos(s.z());
    main = whiten(s, cos_e, noise);
    if (s.y() > pi - margin) {
        copy = whiten({s.x(), s.y() - 2 * pi, s.z()}, cos_e, noise);
        return 2;
    }
    if (s.y() < -pi + margin) {
        copy = whiten({s.x(), s.y() + 2 * pi, s.z()}, cos_e, noise);
        return 2;
    }
    return 1;
}

// to_spherical(points[idx[j]], sensor) into out[j] for j < n, the same floats: the two atan2
// four points at a time (atan2_float4), the rest as to_spherical computes it.
void to_spherical_batch(std::span<const Eigen::Vector3f> points,
                        const std::uint32_t* idx,
                        std::size_t n,
                        const Eigen::Vector3f& sensor,
                        Eigen::Vector3f* out) {
    std::size_t j = 0;
    for (; j + 4 <= n; j += 4) {
        Float4 dx, dy, dz, horizontal;
        for (int l = 0; l < 4; ++l) {
            const Eigen::Vector3f d = points[idx[j + l]] - sensor;
            dx[l] = d.x();
            dy[l] = d.y();
            dz[l] = d.z();
            horizontal[l] = hypot_float(d.x(), d.y());
            out[j + l].x() = d.norm();
        }
        const Float4 azimuth = atan2_float4(dy, dx), elevation = atan2_float4(dz, horizontal);
        for (int l = 0; l < 4; ++l) {
            out[j + l].y() = azimuth[l];
            out[j + l].z() = elevation[l];
        }
    }
    for (; j < n; ++j) out[j] = to_spherical(points[idx[j]], sensor);
}

// f(i, to_spherical(points[i], sensor)) for each i in [begin, end) with keep(i), in order; the
// spherical coordinates computed in batches (to_spherical_batch). keep runs ahead of f by up to
// a batch, so it must not depend on what f did.
template <class Keep, class F>
void for_each_spherical(std::span<const Eigen::Vector3f> points,
                        std::size_t begin,
                        std::size_t end,
                        const Eigen::Vector3f& sensor,
                        Keep&& keep,
                        F&& f) {
    constexpr std::size_t kBatch = 64;
    std::uint32_t idx[kBatch];
    Eigen::Vector3f s[kBatch];
    for (std::size_t i = begin; i < end;) {
        std::size_t n = 0;
        for (; i < end && n < kBatch; ++i)
            if (keep(i)) idx[n++] = static_cast<std::uint32_t>(i);
        to_spherical_batch(points, idx, n, sensor, s);
        for (std::size_t j = 0; j < n; ++j) f(static_cast<std::size_t>(idx[j]), s[j]);
    }
}

// Whitened points of `points`, each followed by its shifted copy when it lies within `margin`
// of the azimuth seam, non-finite ones left out; ids 2 i (point i) and 2 i + 1 (its copy).
// Parallel; the order is the input's.
void whiten_all(std::span<const Eigen::Vector3f> points,
                const Eigen::Vector3f& sensor,
                const SphericalNoise& noise,
                float margin,
                int threads,
                std::vector<Eigen::Vector3f>& out,
                std::vector<std::uint32_t>& ids) {
    const std::size_t n = points.size();
    std::vector<Eigen::Vector3f> main(n), shifted(n);
    std::vector<std::uint8_t> count(n, 0);
    parallel_for_chunks(
        n, threads,
        [&](std::size_t begin, std::size_t end) {
            for_each_spherical(
                points, begin, end, sensor, [&](std::size_t i) { return is_finite(points[i]); },
                [&](std::size_t i, const Eigen::Vector3f& s) {
                    count[i] = whiten_with_copy(s, noise, margin, main[i], shifted[i]);
                });
        },
        4096);
    out.clear();
    ids.clear();
    out.reserve(n + n / 4);
    ids.reserve(n + n / 4);
    for (std::size_t i = 0; i < n; ++i) {
        const auto id = static_cast<std::uint32_t>(2 * i);
        if (count[i] >= 1) {
            out.push_back(main[i]);
            ids.push_back(id);
        }
        if (count[i] == 2) {
            out.push_back(shifted[i]);
            ids.push_back(id + 1);
        }
    }
}

// 0 .. n - 1 ordered by all[i].x(), stable: a least-significant-digit radix sort on the float's
// bits mapped to an unsigned order, less the smallest key: two passes of 13 bits where the keys
// span under 2^26 (positive ranges within about a factor of 2^8 of each other), else
// passes of 11 bits as needed (three, as before, for any floats). The arrays are left uninitialised
// (every entry is written before it is read): value-initialised, they were zeroed on every detect.
std::unique_ptr<std::uint32_t[]> order_by_range(const std::vector<Eigen::Vector3f>& all) {
    const std::size_t n = all.size();
    auto key = std::make_unique_for_overwrite<std::uint32_t[]>(n);
    auto order = std::make_unique_for_overwrite<std::uint32_t[]>(n);
    auto next = std::make_unique_for_overwrite<std::uint32_t[]>(n);
    std::uint32_t lo = std::numeric_limits<std::uint32_t>::max(), hi = 0;
    for (std::size_t i = 0; i < n; ++i) {
        const auto bits = std::bit_cast<std::uint32_t>(all[i].x());
        key[i] = bits ^ ((bits >> 31) ? 0xFFFFFFFFu : 0x80000000u);  // negatives reversed
        lo = std::min(lo, key[i]);
        hi = std::max(hi, key[i]);
        order[i] = static_cast<std::uint32_t>(i);
    }
    const int width = n == 0 ? 0 : std::bit_width(hi - lo);
    const int digit = width <= 26 ? 13 : 11;
    std::vector<std::uint32_t> start(std::size_t{1} << digit);
    const std::uint32_t mask = (1u << digit) - 1;
    for (int shift = 0; shift < width; shift += digit) {
        std::fill(start.begin(), start.end(), 0u);
        for (std::size_t i = 0; i < n; ++i) ++start[((key[i] - lo) >> shift) & mask];
        std::uint32_t sum = 0;
        for (std::uint32_t& c : start) sum += std::exchange(c, sum);
        for (std::size_t j = 0; j < n; ++j) {
            const std::uint32_t i = order[j];
            next[start[((key[i] - lo) >> shift) & mask]++] = i;
        }
        order.swap(next);
    }
    return order;
}

}  // namespace

SphericalIndex::SphericalIndex(std::span<const Eigen::Vector3f> points,
                               const Eigen::Vector3f& sensor,
                               const SphericalNoise& noise,
                               double seam_margin_rad,
                               int threads) {
    std::vector<Eigen::Vector3f> all;
    std::vector<std::uint32_t> ids;
    whiten_all(points, sensor, noise, static_cast<float>(seam_margin_rad), threads, all, ids);
    build(all, ids);
}

SphericalIndex::SphericalIndex(const std::vector<Eigen::Vector3f>& whitened,
                               const std::vector<std::uint32_t>& ids) {
    build(whitened, ids);
}

void SphericalIndex::build(const std::vector<Eigen::Vector3f>& all,
                           const std::vector<std::uint32_t>& ids) {
    const std::size_t n = all.size();
    if (n == 0) return;
    // The grid: about kPointsPerCell points a cell were they spread evenly (a cell is searched
    // by range, so a full one costs a few probes of first_not_below), at most 4 n + 64 cells.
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
    // By range (a stable radix sort), then a stable counting sort by cell: each cell's points
    // come out sorted by range. Ties in range may come in any order: the k nearest are ordered
    // by (distance, id), not by where a point sits in its cell.
    const std::unique_ptr<std::uint32_t[]> by_range = order_by_range(all);
    g.start.assign(cells + 1, 0);
    auto cell_index = std::make_unique_for_overwrite<std::uint32_t[]>(n);
    for (std::size_t i = 0; i < n; ++i) {
        cell_index[i] = static_cast<std::uint32_t>(cell_of(all[i]));
        ++g.start[cell_index[i] + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) g.start[c + 1] += g.start[c];
    auto order = std::make_unique_for_overwrite<std::uint32_t[]>(n);
    std::vector<std::uint32_t> fill(g.start.begin(), g.start.end() - 1);
    for (std::size_t j = 0; j < n; ++j) {
        const std::uint32_t i = by_range[j];
        order[fill[cell_index[i]]++] = i;
    }
    whitened_.clear();
    ranges_.clear();
    ids_.clear();
    whitened_.reserve(n);
    ranges_.reserve(n);
    ids_.reserve(n);
    for (std::size_t i = 0; i < n; ++i) {
        whitened_.push_back(all[order[i]]);
        ranges_.push_back(whitened_.back().x());
        ids_.push_back(ids[order[i]]);
    }
}

namespace {

// std::lower_bound(r + begin, r + end, x) - r over sorted, finite r (the partition point, unique):
// from a guess by linear interpolation between the cell's first and last range (a cell's ranges
// spread fairly evenly), widened by doubling steps until it brackets the point, then binary
// search inside the bracket. Binary search over a cell of 256 took 8 to 9 probes.
std::uint32_t first_not_below(const float* r, std::uint32_t begin, std::uint32_t end, float x) {
    if (!(r[begin] < x)) return begin;
    const std::uint32_t last = end - 1;
    if (r[last] < x) return end;
    // Now r[begin] < x <= r[last]: the point lies in (begin, last].
    const float span = r[last] - r[begin];
    const float f = std::clamp((x - r[begin]) / span, 0.0f, 1.0f);
    std::uint32_t guess = begin + static_cast<std::uint32_t>(f * static_cast<float>(last - begin));
    guess = std::clamp(guess, begin + 1, last);
    std::uint32_t lo, hi;  // the point lies in [lo, hi]
    if (r[guess] < x) {
        std::uint32_t step = 1;
        lo = guess + 1;
        while (guess + step < last && r[guess + step] < x) {
            lo = guess + step + 1;
            step *= 2;
        }
        hi = std::min(guess + step, last);
    } else {
        std::uint32_t step = 1;
        hi = guess;
        while (guess - begin > step && !(r[guess - step] < x)) {
            hi = guess - step;
            step *= 2;
        }
        lo = guess - begin > step ? guess - step + 1 : begin + 1;
    }
    return static_cast<std::uint32_t>(std::lower_bound(r + lo, r + hi, x) - r);
}

}  // namespace

inline float SphericalIndex::cell_gap_sq(std::int32_t iu,
                                         std::int32_t ie,
                                         const Eigen::Vector3f& q) const {
    // The query's distance to the cell in (u, e), less the slack.
    const Grid& g = grid_;
    const float slack = kCellSlack * g.cell;
    const float u0 = g.lo_u + static_cast<float>(iu) * g.cell;
    const float e0 = g.lo_e + static_cast<float>(ie) * g.cell;
    const float gu = std::max(0.0f, std::max(u0 - q.y(), q.y() - (u0 + g.cell)) - slack);
    const float ge = std::max(0.0f, std::max(e0 - q.z(), q.z() - (e0 + g.cell)) - slack);
    return gu * gu + ge * ge;
}

void SphericalIndex::search_cell(std::size_t c,
                                 float gap_sq,
                                 const Eigen::Vector3f& q,
                                 knn::Nearest& best) const {
    const std::uint32_t begin = grid_.start[c], end = grid_.start[c + 1];
    if (begin == end) return;
    float bound = best.worst();
    if (beyond(gap_sq, bound)) return;
    // From the query's range outwards, while the range difference alone cannot exceed the k-th.
    const float* r = ranges_.data();
    // Point i if its range difference alone leaves it a chance; false ends the walk. Its
    // squared distance reuses the range term: (q - p).x()^2 is dr^2 bit for bit (a float
    // difference only changes sign when swapped, and 0 + dr^2 is dr^2), so the sum is
    // distance_sq's, in its order.
    auto visit = [&](std::uint32_t i) {
        const float dr = r[i] - q.x();
        const float dr_sq = dr * dr;
        if (beyond(dr_sq + gap_sq, bound)) return false;
        const Eigen::Vector3f& p = whitened_[i];
        const float du = q.y() - p.y(), de = q.z() - p.z();
        const float d = (dr_sq + du * du) + de * de;
        if (d > bound) return true;  // cannot make the k nearest, whatever its id
        best.offer({i, ids_[i], d});
        bound = best.worst();
        return true;
    };
    const std::uint32_t mid = first_not_below(r, begin, end, q.x());
    for (std::uint32_t i = mid; i < end && visit(i); ++i) {
    }
    for (std::uint32_t i = mid; i > begin && visit(i - 1); --i) {
    }
}

bool SphericalIndex::search_within(const Eigen::Vector3f& q,
                                   float hint_sq,
                                   knn::Nearest& best) const {
    // A point within the hint differs from the query by at most its root in u and in e, so
    // only the cells that span [q - reach, q + reach] can hold one; they are the cells build()
    // files such points in, as its truncation is monotone (the reach's slack is far above float
    // rounding). With a tight hint (the goal case: 2 to 8 sigmas, cells of 10) these are one to
    // four cells, found without walking rings of cells around the query.
    constexpr std::int32_t kMaxSpan = 3;  // cells a side; more: the rings are cheaper
    if (!(hint_sq < std::numeric_limits<float>::infinity())) return false;
    const Grid& g = grid_;
    const float scale = std::max(std::abs(q.y()), std::abs(q.z()));
    const float reach = std::sqrt(hint_sq) * 1.001f + 1e-3f + scale * 1e-6f;
    auto column = [&](float v, float lo0, std::int32_t n) {
        const float f = std::clamp((v - lo0) * g.inv_cell, 0.0f, static_cast<float>(n - 1));
        return static_cast<std::int32_t>(f);
    };
    const std::int32_t u0 = column(q.y() - reach, g.lo_u, g.nu);
    const std::int32_t u1 = column(q.y() + reach, g.lo_u, g.nu);
    const std::int32_t e0 = column(q.z() - reach, g.lo_e, g.ne);
    const std::int32_t e1 = column(q.z() + reach, g.lo_e, g.ne);
    if (u1 - u0 >= kMaxSpan || e1 - e0 >= kMaxSpan) return false;
    struct CellGap {
        float gap_sq;
        std::size_t cell;
    };
    CellGap cells[kMaxSpan * kMaxSpan];
    std::size_t count = 0;
    for (std::int32_t ie = e0; ie <= e1; ++ie)
        for (std::int32_t iu = u0; iu <= u1; ++iu) {
            const float gap_sq = cell_gap_sq(iu, ie, q);
            if (beyond(gap_sq, best.worst())) continue;
            const std::size_t c = static_cast<std::size_t>(ie) * static_cast<std::size_t>(g.nu) +
                                  static_cast<std::size_t>(iu);
            if (g.start[c] == g.start[c + 1]) continue;
            std::size_t b = count++;
            for (; b > 0 && gap_sq < cells[b - 1].gap_sq; --b) cells[b] = cells[b - 1];
            cells[b] = {gap_sq, c};
        }
    for (std::size_t a = 0; a < count; ++a) {
        if (beyond(cells[a].gap_sq, best.worst())) break;  // the rest are farther still
        search_cell(cells[a].cell, cells[a].gap_sq, q, best);
    }
    return true;
}

void SphericalIndex::knn(const Eigen::Vector3f& q,
                         std::size_t k,
                         std::vector<SphericalNeighbor>& out,
                         float hint_sq) const {
    out.clear();
    if (whitened_.empty() || k == 0) return;
    k = std::min(k, whitened_.size());
    knn::Nearest best(out, k, hint_sq);
    const Grid& g = grid_;
    if (search_within(q, hint_sq, best)) {
        best.finish();
        return;
    }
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
    // A ring's cells, nearest first for the first rings (the k-th found shrinks sooner, so more
    // of the others are skipped by their gap); the result does not depend on the order.
    constexpr std::int32_t kSortedRings = 2;
    // Left uninitialised (a std::pair array was zeroed on every query: 6 M instructions on the
    // goal case); only the first `count` entries are read.
    struct CellGap {
        float gap_sq;
        std::size_t cell;
    };
    CellGap cells[8 * kSortedRings];
    for (std::int32_t ring = first_ring; ring <= last_ring; ++ring) {
        if (ring > 0) {
            // Every cell of this ring and beyond is at least this far from the query.
            const float bound = (static_cast<float>(ring - 1) + inner) * g.cell;
            if (beyond(bound * bound, best.worst())) break;
        }
        std::size_t count = 0;
        const bool sorted = ring <= kSortedRings;
        auto visit = [&](std::int32_t iu, std::int32_t ie) {
            // A cell beyond the k-th found now stays beyond it (it only shrinks): skipped
            // before its bounds are read or it is sorted.
            const float gap_sq = cell_gap_sq(iu, ie, q);
            if (beyond(gap_sq, best.worst())) return;
            const std::size_t c = static_cast<std::size_t>(ie) * static_cast<std::size_t>(g.nu) +
                                  static_cast<std::size_t>(iu);
            if (grid_.start[c] == grid_.start[c + 1]) return;
            if (sorted)
                cells[count++] = {gap_sq, c};
            else
                search_cell(c, gap_sq, q, best);
        };
        const std::int32_t u_lo = std::max(qu - ring, 0), u_hi = std::min(qu + ring, g.nu - 1);
        const std::int32_t e_lo = std::max(qe - ring, 0), e_hi = std::min(qe + ring, g.ne - 1);
        for (std::int32_t ie = e_lo; ie <= e_hi; ++ie) {
            const bool edge_row = ie == qe - ring || ie == qe + ring;
            if (edge_row) {
                for (std::int32_t iu = u_lo; iu <= u_hi; ++iu) visit(iu, ie);
                continue;
            }
            if (qu - ring >= 0 && qu - ring < g.nu) visit(qu - ring, ie);
            if (qu + ring >= 0 && qu + ring < g.nu) visit(qu + ring, ie);
        }
        if (!sorted) continue;
        for (std::size_t a = 1; a < count; ++a)
            for (std::size_t b = a; b > 0 && cells[b].gap_sq < cells[b - 1].gap_sq; --b)
                std::swap(cells[b], cells[b - 1]);
        for (std::size_t a = 0; a < count; ++a) {
            if (beyond(cells[a].gap_sq, best.worst())) break;  // the rest are farther still
            search_cell(cells[a].cell, cells[a].gap_sq, q, best);
        }
    }
    best.finish();
}

namespace {

// A bound on the k-th squared distance of the whitened query w for SphericalIndex::knn, from the
// previous query's k neighbours (k distinct points of the set; infinity with fewer). Queries come
// in an order where neighbours are close (map voxels by key, scan points by beam), so it is
// usually tight, and the search prunes with it from its first cell.
float hint_from(const SphericalIndex& set,
                const std::vector<SphericalNeighbor>& previous,
                std::size_t k,
                const Eigen::Vector3f& w) {
    if (previous.size() != k) return std::numeric_limits<float>::infinity();
    float hint_sq = 0.0f;
    for (const SphericalNeighbor& nb : previous)
        hint_sq = std::max(hint_sq, distance_sq(w, set.whitened(nb.index)));
    return hint_sq;
}

// D^2 of a query (spherical s, whitened w) from its k nearest: the smallest corrected distance.
float score_of(const SphericalIndex& set,
               const std::vector<SphericalNeighbor>& neighbours,
               const Eigen::Vector3f& s,
               const Eigen::Vector3f& w,
               const DistanceConfig& config) {
    if (neighbours.empty()) return config.empty_score;
    const VoxelCorrection correction(s.x(), config.half_voxel_m, config.noise);
    float best = std::numeric_limits<float>::infinity();
    for (const SphericalNeighbor& nb : neighbours)
        best = std::min(best, correction.distance_sq(w - set.whitened(nb.index)));
    return best;
}

}  // namespace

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
            auto keep = [&](std::size_t i) {
                if (!is_finite(queries[i])) {
                    out[i] = std::numeric_limits<float>::quiet_NaN();
                    return false;
                }
                return observed.empty() || observed[i] != 0;  // Algorithm 1: no change
            };
            for_each_spherical(queries, begin, end, sensor, keep,
                               [&](std::size_t i, const Eigen::Vector3f& s) {
                                   const Eigen::Vector3f w = whiten(s, config.noise);
                                   set.knn(w, k, neighbours, hint_from(set, neighbours, k, w));
                                   out[i] = score_of(set, neighbours, s, w, config);
                               });
        },
        256);
    return out;
}

namespace {

// The queries' box in whitened (range, elevation), widened by the margin on every side.
struct CullBox {
    float r_lo = std::numeric_limits<float>::infinity(), r_hi = -r_lo;
    float e_lo = r_lo, e_hi = -r_lo;

    void widen(float margin) {
        r_lo -= margin;
        r_hi += margin;
        e_lo -= margin;
        e_hi += margin;
    }
    bool contains(const Eigen::Vector3f& w) const {
        return w.x() >= r_lo && w.x() <= r_hi && w.z() >= e_lo && w.z() <= e_hi;
    }
    // How far a whitened query inside the box is from its faces: every point outside the box
    // differs from it by more than this in range or in elevation.
    float clearance(const Eigen::Vector3f& w) const {
        return std::min({w.x() - r_lo, r_hi - w.x(), w.z() - e_lo, e_hi - w.z()});
    }
};

// A test on the raw point, with no atan2, that is true only for points whose whitened range or
// elevation (as to_spherical and whiten compute them in float) lies outside the box: range
// against the box's range limits, elevation by its tangent dz / horizontal against the tangents
// of the box's elevation limits. Both in double with slack (1e-4 rad, a relative 1e-5 in range)
// far above float rounding (~1e-7), so what it calls outside is outside; the points it lets
// through are whitened and tested exactly.
class OutsideTest {
  public:
    OutsideTest(const CullBox& box, const SphericalNoise& noise) {
        constexpr double kSlackRad = 1e-4, kSlackRange = 1e-5, kHalfPi = std::numbers::pi / 2;
        const double sigma_r = static_cast<float>(noise.sigma_range_m);
        const double sigma_e = static_cast<float>(noise.sigma_elevation_rad);
        r_min_ = box.r_lo * sigma_r * (1 - kSlackRange);
        r_max_ = box.r_hi * sigma_r * (1 + kSlackRange);
        const double lo = box.e_lo * sigma_e - kSlackRad, hi = box.e_hi * sigma_e + kSlackRad;
        below_ = lo > -kHalfPi;
        above_ = hi < kHalfPi;
        tan_lo_ = below_ ? std::tan(lo) : 0.0;
        tan_hi_ = above_ ? std::tan(hi) : 0.0;
    }
    bool operator()(const Eigen::Vector3f& p, const Eigen::Vector3f& sensor) const {
        const Eigen::Vector3f d = p - sensor;  // as to_spherical rounds it
        const double dx = d.x(), dy = d.y(), dz = d.z();
        const double h_sq = dx * dx + dy * dy, r_sq = h_sq + dz * dz;
        if ((r_min_ > 0 && r_sq < r_min_ * r_min_) || r_sq > r_max_ * r_max_) return true;
        const double h = std::sqrt(h_sq);
        return (below_ && dz < h * tan_lo_) || (above_ && dz > h * tan_hi_);
    }

  private:
    double r_min_ = 0, r_max_ = 0, tan_lo_ = 0, tan_hi_ = 0;
    bool below_ = false, above_ = false;
};

// The set points `take(i, s, main, copy)` keeps (it whitens point i, at spherical s, and returns
// 0, 1 or 2 points: main, then its seam copy) among those `pre(i)` lets through, with ids 2 i and
// 2 i + 1, in set order: blocks of points in parallel, joined in order. No array over the whole
// set is whitened and then compacted (two 7.7 MB arrays on the goal case, fresh pages on every
// detect).
template <class Pre, class Take>
void gather(std::span<const Eigen::Vector3f> set,
            const Eigen::Vector3f& sensor,
            int threads,
            Pre&& pre,
            Take&& take,
            std::vector<Eigen::Vector3f>& out,
            std::vector<std::uint32_t>& ids) {
    const std::size_t n = set.size();
    constexpr std::size_t kBlock = 8192;
    const std::size_t blocks = (n + kBlock - 1) / kBlock;
    std::vector<std::vector<Eigen::Vector3f>> part(blocks);
    std::vector<std::vector<std::uint32_t>> part_ids(blocks);
    parallel_for_chunks(
        blocks, threads,
        [&](std::size_t b0, std::size_t b1) {
            Eigen::Vector3f main, copy;
            for (std::size_t b = b0; b < b1; ++b)
                for_each_spherical(set, b * kBlock, std::min(n, (b + 1) * kBlock), sensor, pre,
                                   [&](std::size_t i, const Eigen::Vector3f& s) {
                                       const int c = take(i, s, main, copy);
                                       if (c == 0) return;
                                       const auto id = static_cast<std::uint32_t>(2 * i);
                                       part[b].push_back(main);
                                       part_ids[b].push_back(id);
                                       if (c == 2) {
                                           part[b].push_back(copy);
                                           part_ids[b].push_back(id + 1);
                                       }
                                   });
        },
        1);
    std::size_t total = 0;
    for (const auto& p : part) total += p.size();
    out.clear();
    ids.clear();
    out.reserve(total);
    ids.reserve(total);
    for (std::size_t b = 0; b < blocks; ++b) {
        out.insert(out.end(), part[b].begin(), part[b].end());
        ids.insert(ids.end(), part_ids[b].begin(), part_ids[b].end());
    }
}

// A run of set points and the whitened bounds of its box.
struct PointGroup {
    std::uint32_t begin = 0, end = 0;
    bool bounded = false;  // false: the box is not finite (a point is not), the run is kept
    WhitenedBounds bounds;
};

// The runs of config.set_groups, or else of 64 consecutive points each (their box: NaN
// coordinates do not widen it, infinite ones make it infinite), with their whitened bounds.
// Parallel; the same for any thread count.
std::vector<PointGroup> group_points(std::span<const Eigen::Vector3f> set,
                                     const Eigen::Vector3f& sensor,
                                     const DistanceConfig& config,
                                     float seam_margin,
                                     int threads) {
    constexpr std::size_t kRun = 64;
    const std::size_t n = set.size();
    std::vector<SetGroup> own;
    std::span<const SetGroup> runs = config.set_groups;
    if (runs.empty()) {
        own.resize((n + kRun - 1) / kRun);
        parallel_for_chunks(
            own.size(), threads,
            [&](std::size_t r0, std::size_t r1) {
                for (std::size_t r = r0; r < r1; ++r) {
                    float l[3], h[3];
                    for (int a = 0; a < 3; ++a) {
                        l[a] = std::numeric_limits<float>::infinity();
                        h[a] = -l[a];
                    }
                    const std::size_t end = std::min(n, (r + 1) * kRun);
                    for (std::size_t i = r * kRun; i < end; ++i)
                        for (int a = 0; a < 3; ++a) {
                            const float v = set[i][a];
                            l[a] = v < l[a] ? v : l[a];
                            h[a] = v > h[a] ? v : h[a];
                        }
                    own[r] = {static_cast<std::uint32_t>(r * kRun), static_cast<std::uint32_t>(end),
                              Eigen::Vector3f(l[0], l[1], l[2]), Eigen::Vector3f(h[0], h[1], h[2])};
                }
            },
            64);
        runs = own;
    }
    std::vector<PointGroup> out(runs.size());
    parallel_for_chunks(
        runs.size(), threads,
        [&](std::size_t g0, std::size_t g1) {
            for (std::size_t g = g0; g < g1; ++g) {
                const SetGroup& r = runs[g];
                PointGroup& pg = out[g];
                pg.end = std::min<std::uint32_t>(r.end, static_cast<std::uint32_t>(n));
                pg.begin = std::min(r.begin, pg.end);
                pg.bounded = is_finite(r.lo) && is_finite(r.hi);
                if (pg.bounded)
                    pg.bounds = whitened_bounds(r.lo, r.hi, sensor, config.noise, seam_margin);
            }
        },
        256);
    return out;
}

// QueryCells over the queries with need[i] >= 0, one grid for each class of needs (up to 2 base,
// up to 4 base, ...; the last class the rest), so that a few queries of large need (far from
// every surface) do not make the cells of all of them coarse.
std::vector<QueryCells> cells_by_need(std::span<const Eigen::Vector3f> whitened,
                                      std::span<const float> need,
                                      float base) {
    constexpr int kClasses = 6;
    std::vector<QueryCells> out;
    std::vector<float> part(need.size());
    float lo = -1.0f;  // the class holds needs in (lo, hi]
    for (int c = 0; c < kClasses; ++c) {
        const float hi = c + 1 == kClasses ? std::numeric_limits<float>::infinity()
                                           : base * static_cast<float>(2 << c);
        bool any = false;
        for (std::size_t i = 0; i < need.size(); ++i) {
            const bool in = need[i] > lo && need[i] <= hi;
            part[i] = in ? need[i] : -1.0f;
            any = any || in;
        }
        if (any) out.emplace_back(whitened, part);
        lo = hi;
    }
    return out;
}

// culled_distances leaves groups out only where that leaves out at least this share of the set.
constexpr double kMinGroupedOut = 0.25;

// What gathering does with a point, by its group.
enum GroupMark : std::uint8_t {
    kTest = 0,     // each point tested (the box, the reach)
    kLeftOut = 1,  // the group is clear of every query (QueryCells::clear_of): left out untested
    kInside = 2,   // the group's bounds lie in the box and within reach: kept untested
};

// left[i] for the points of each group: kLeftOut where the group is clear of every query of
// `cells`, else kInside where inside(bounds), else kTest. Returns the groups' clear flags.
template <class Inside>
std::vector<std::uint8_t> mark_groups(const std::vector<PointGroup>& groups,
                                      const std::vector<QueryCells>& cells,
                                      int threads,
                                      Inside&& inside,
                                      std::vector<std::uint8_t>& left) {
    std::vector<std::uint8_t> clear(groups.size(), 0);
    parallel_for_chunks(
        groups.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t g = begin; g < end; ++g) {
                const PointGroup& pg = groups[g];
                bool c = pg.bounded;
                for (std::size_t j = 0; j < cells.size() && c; ++j)
                    c = cells[j].clear_of(pg.bounds);
                clear[g] = c;
                const GroupMark m =
                    c ? kLeftOut : (pg.bounded && inside(pg.bounds) ? kInside : kTest);
                std::fill(left.begin() + pg.begin, left.begin() + pg.end, m);
            }
        },
        256);
    return clear;
}

// score_of over the k nearest of two disjoint indexes together (na from a, nb from b).
float merged_score(const SphericalIndex& a,
                   const std::vector<SphericalNeighbor>& na,
                   const SphericalIndex& b,
                   const std::vector<SphericalNeighbor>& nb,
                   std::size_t k,
                   const Eigen::Vector3f& s,
                   const Eigen::Vector3f& w,
                   const DistanceConfig& config) {
    if (na.empty() && nb.empty()) return config.empty_score;
    const VoxelCorrection correction(s.x(), config.half_voxel_m, config.noise);
    float best = std::numeric_limits<float>::infinity();
    std::size_t i = 0, j = 0;
    for (std::size_t taken = 0; taken < k && (i < na.size() || j < nb.size()); ++taken) {
        const bool from_a = j == nb.size() || (i < na.size() && before(na[i], nb[j]));
        const Eigen::Vector3f& p = from_a ? a.whitened(na[i++].index) : b.whitened(nb[j++].index);
        best = std::min(best, correction.distance_sq(w - p));
    }
    return best;
}

}  // namespace

std::vector<float> culled_distances(std::span<const Eigen::Vector3f> set,
                                    std::span<const Eigen::Vector3f> queries,
                                    std::span<const std::uint8_t> observed,
                                    const Eigen::Vector3f& sensor,
                                    const DistanceConfig& config,
                                    double seam_margin_rad,
                                    int threads,
                                    CullStats* stats) {
    const std::size_t nq = queries.size(), n = set.size();
    const float reach_sq = config.set_reach_m * config.set_reach_m;
    auto in_set = [&](const Eigen::Vector3f& p) { return (p - sensor).squaredNorm() <= reach_sq; };
    std::vector<float> out(nq, 0.0f);
    const auto k = static_cast<std::size_t>(std::max(1, config.k));
    CullStats local;
    local.set_points = n;

    // 1. The queries, whitened once, and their box.
    std::vector<Eigen::Vector3f> qs(nq), qw(nq);
    std::vector<std::uint8_t> use(nq, 0);
    parallel_for_chunks(
        nq, threads,
        [&](std::size_t begin, std::size_t end) {
            auto keep = [&](std::size_t i) {
                if (!is_finite(queries[i])) {
                    out[i] = std::numeric_limits<float>::quiet_NaN();
                    return false;
                }
                return observed.empty() || observed[i] != 0;  // Algorithm 1: no change
            };
            for_each_spherical(queries, begin, end, sensor, keep,
                               [&](std::size_t i, const Eigen::Vector3f& s) {
                                   qs[i] = s;
                                   qw[i] = whiten(s, config.noise);
                                   use[i] = 1;
                               });
        },
        1024);
    CullBox box;
    for (std::size_t i = 0; i < nq; ++i) {
        if (!use[i]) continue;
        ++local.queries;
        box.r_lo = std::min(box.r_lo, qw[i].x());
        box.r_hi = std::max(box.r_hi, qw[i].x());
        box.e_lo = std::min(box.e_lo, qw[i].z());
        box.e_hi = std::max(box.e_hi, qw[i].z());
    }
    if (local.queries == 0) {
        if (stats) *stats = local;
        return out;
    }
    const float cull_margin = std::max(0.0f, config.cull_margin);
    box.widen(cull_margin);

    // 2. The groups of set points clear of every query by the margin are left out whole
    // (occupancy_cull.hpp); of the others, the points in the box, whitened (with their seam
    // copies). A point left out is then at least min(margin, clearance in the box) from each
    // query.
    const auto margin = static_cast<float>(seam_margin_rad);
    const std::vector<PointGroup> groups = group_points(set, sensor, config, margin, threads);
    std::vector<std::uint8_t> left(n, kTest);
    {
        std::vector<float> need(nq, -1.0f);
        for (std::size_t i = 0; i < nq; ++i)
            if (use[i]) need[i] = cull_margin;
        // Bounds in the box and a box within reach: every point passes the box's tests (they
        // call outside only what is) and the reach's (float squaredNorm: relative 1e-6).
        const double sigma_r = static_cast<float>(config.noise.sigma_range_m);
        auto inside = [&](const WhitenedBounds& b) {
            const double r = b.r_hi * sigma_r;
            return b.r_lo >= box.r_lo && b.r_hi <= box.r_hi && b.e_lo >= box.e_lo &&
                   b.e_hi <= box.e_hi &&
                   r * r * (1 + 1e-5) <= static_cast<double>(reach_sq) * (1 - 1e-5);
        };
        const std::vector<std::uint8_t> clear =
            mark_groups(groups, {QueryCells(qw, need)}, threads, inside, left);
        for (std::size_t g = 0; g < groups.size(); ++g)
            if (clear[g]) local.grouped_out += groups[g].end - groups[g].begin;
        // Leaving groups out bounds every query's clearance by the margin, and the queries whose
        // k-th lies beyond it go to the second pass: worth it only where much is left out (the
        // goal case: 63 %; the office, which its scanner sees all round: 5 %, and this stage 6 %
        // more instructions with them left out than kept; docs/benchmarks.md, Round 8).
        if (static_cast<double>(local.grouped_out) < kMinGroupedOut * static_cast<double>(n)) {
            for (std::size_t g = 0; g < groups.size(); ++g)
                if (clear[g])
                    std::fill(left.begin() + groups[g].begin, left.begin() + groups[g].end,
                              inside(groups[g].bounds) ? kInside : kTest);
            local.grouped_out = 0;
        }
    }
    // Below this distance (squared) no left-out group's point lies from any query.
    const float group_clear_sq =
        local.grouped_out > 0 ? cull_margin * cull_margin : std::numeric_limits<float>::infinity();
    const OutsideTest outside(box, config.noise);
    std::vector<std::uint8_t> count(n, 0);
    std::vector<Eigen::Vector3f> kept;
    std::vector<std::uint32_t> ids;
    gather(
        set, sensor, threads,
        [&](std::size_t i) {
            if (left[i] == kLeftOut || !is_finite(set[i])) return false;
            return left[i] == kInside || (!outside(set[i], sensor) && in_set(set[i]));
        },
        [&](std::size_t i, const Eigen::Vector3f& s, Eigen::Vector3f& main, Eigen::Vector3f& copy) {
            const int c = whiten_with_copy(s, config.noise, margin, main, copy);
            if (!box.contains(main)) return 0;
            count[i] = static_cast<std::uint8_t>(c);
            return c;
        },
        kept, ids);
    local.indexed = static_cast<std::size_t>(n - std::count(count.begin(), count.end(), 0));
    const SphericalIndex index(kept, ids);

    // 3. Each query against the culled index, where its k nearest provably are the full set's.
    // The others keep their k-th distance found (infinite with fewer than k).
    constexpr float kInf = std::numeric_limits<float>::infinity();
    std::vector<std::uint8_t> redo(nq, 0);
    std::vector<float> kth_sq(nq, kInf);
    // The k nearest found of the queries left, for step 4 (only theirs are written: no zeroing).
    struct Found {
        std::uint32_t index, id;
        float distance_sq;
    };
    const auto found = std::make_unique_for_overwrite<Found[]>(nq * k);
    parallel_for_chunks(
        nq, threads,
        [&](std::size_t begin, std::size_t end) {
            std::vector<SphericalNeighbor> neighbours;
            neighbours.reserve(k + 1);
            for (std::size_t i = begin; i < end; ++i) {
                if (!use[i]) continue;
                index.knn(qw[i], k, neighbours, hint_from(index, neighbours, k, qw[i]));
                const float g = box.clearance(qw[i]);
                // Points left out are at least min(g^2, group_clear_sq) (1 - 1e-6) away, float
                // rounding included.
                const float clear_sq = std::min(g * g, group_clear_sq) * 0.9999f;
                if (neighbours.size() == k && neighbours.back().distance_sq < clear_sq) {
                    out[i] = score_of(index, neighbours, qs[i], qw[i], config);
                    continue;
                }
                redo[i] = 1;
                if (neighbours.size() != k) continue;
                kth_sq[i] = neighbours.back().distance_sq;
                for (std::size_t j = 0; j < k; ++j)
                    found[i * k + j] = {neighbours[j].index, neighbours[j].id,
                                        neighbours[j].distance_sq};
            }
        },
        256);
    local.fallback = static_cast<std::size_t>(std::count(redo.begin(), redo.end(), 1));
    if (local.fallback == 0) {
        if (stats) *stats = local;
        return out;
    }

    // 4. The queries left: nothing farther than their k-th distance found can be among their k
    // nearest, so the left-out points within that of them (a second box around those queries,
    // widened against float rounding) are indexed too and both indexes' k nearest merged. Should
    // one of them have found fewer than k, they are scored against the full index.
    CullBox second;
    bool bounded = true;
    std::vector<Eigen::Vector3f> redo_w;
    std::vector<float> redo_need;
    for (std::size_t i = 0; i < nq && bounded; ++i) {
        if (!redo[i]) continue;
        bounded = std::isfinite(kth_sq[i]);
        const Eigen::Vector3f& w = qw[i];
        const float reach =
            std::sqrt(kth_sq[i]) * 1.001f + (std::abs(w.x()) + std::abs(w.z())) * 1e-6f;
        redo_w.push_back(w);
        redo_need.push_back(reach);
        second.r_lo = std::min(second.r_lo, w.x() - reach);
        second.r_hi = std::max(second.r_hi, w.x() + reach);
        second.e_lo = std::min(second.e_lo, w.z() - reach);
        second.e_hi = std::max(second.e_hi, w.z() + reach);
    }
    if (!bounded) {
        std::vector<Eigen::Vector3f> within;  // the set within reach, in order (rarely needed)
        for (const Eigen::Vector3f& p : set)
            if (in_set(p)) within.push_back(p);
        const SphericalIndex full(within, sensor, config.noise, seam_margin_rad, threads);
        const std::vector<float> again = distances(full, queries, redo, sensor, config, threads);
        for (std::size_t i = 0; i < nq; ++i)
            if (redo[i]) out[i] = again[i];
        local.full_index = true;
        if (stats) *stats = local;
        return out;
    }
    // The groups clear of every query left by its reach hold none of their k nearest.
    mark_groups(
        groups, cells_by_need(redo_w, redo_need, std::max(cull_margin, 1.0f)), threads,
        [](const WhitenedBounds&) { return false; }, left);
    const OutsideTest outside_second(second, config.noise);
    gather(
        set, sensor, threads,
        [&](std::size_t i) {
            return left[i] != kLeftOut && count[i] == 0 && is_finite(set[i]) &&
                   !outside_second(set[i], sensor) && in_set(set[i]);
        },
        [&](std::size_t, const Eigen::Vector3f& s, Eigen::Vector3f& main, Eigen::Vector3f& copy) {
            const int c = whiten_with_copy(s, config.noise, margin, main, copy);
            return second.contains(main) ? c : 0;
        },
        kept, ids);
    local.indexed_second = static_cast<std::size_t>(
        std::count_if(ids.begin(), ids.end(), [](std::uint32_t id) { return id % 2 == 0; }));
    const SphericalIndex more(kept, ids);
    parallel_for_chunks(
        nq, threads,
        [&](std::size_t begin, std::size_t end) {
            std::vector<SphericalNeighbor> a, b;
            a.reserve(k + 1);
            b.reserve(k + 1);
            for (std::size_t i = begin; i < end; ++i) {
                if (!redo[i]) continue;
                a.clear();
                for (std::size_t j = 0; j < k; ++j) {
                    const Found& f = found[i * k + j];
                    a.push_back({f.index, f.id, f.distance_sq});
                }
                more.knn(qw[i], k, b, hint_from(more, b, k, qw[i]));  // the last one's k
                out[i] = merged_score(index, a, more, b, k, qs[i], qw[i], config);
            }
        },
        64);
    if (stats) *stats = local;
    return out;
}

}  // namespace mapdiff::occupancy
