#include "mapdiff/methods/gmm_em.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff::gmm {

struct PointCells {
    std::vector<std::uint32_t> cell_of;   // per point
    std::vector<Eigen::Vector3d> lo, hi;  // per cell, the box of its points
};

namespace {

// Posteriors below this are not summed: they change no moment by more than 1e-12 of a point.
constexpr double kNegligible = 1e-12;
constexpr double kNegligibleLog = -27.6;  // log(1e-12)

inline void add_point(Moments& m, double r, const Eigen::Vector3d& d) {
    m.r += r;
    m.s1 += r * d;
    m.s2[0] += r * d.x() * d.x();
    m.s2[1] += r * d.x() * d.y();
    m.s2[2] += r * d.x() * d.z();
    m.s2[3] += r * d.y() * d.y();
    m.s2[4] += r * d.y() * d.z();
    m.s2[5] += r * d.z() * d.z();
}

void add_moments(Moments& into, const Moments& m) {
    into.r += m.r;
    into.s1 += m.s1;
    for (int j = 0; j < 6; ++j) into.s2[j] += m.s2[j];
    into.hard += m.hard;
    into.hard_term += m.hard_term;
}

struct ChunkSums {
    std::vector<Moments> moments;
    double log_likelihood = 0;
    std::size_t replayed = 0;
    std::size_t evaluated = 0;
};

// Replay::previous's terms of one chunk, and which components are new against it.
struct ChunkReplay {
    const PointTerms::Chunk* previous = nullptr;  // null: evaluate every point
    const std::uint32_t* owner = nullptr;         // previous E-step's owners, by point index
    std::uint32_t replaced = 0;
    std::span<const std::uint32_t> fresh;  // `replaced` and the appended components
};

// A margin of a whole nat on top of the E-step's: the density bound and the density are
// rounded differently, and a fresh component must add exactly 0 where a point is replayed.
constexpr double kReplaySlack = 1.0;

bool replayable(const ChunkReplay& r,
                const std::vector<Prepared>& prepared,
                const Eigen::Vector3d& x,
                std::size_t j) {
    const PointTerms::Chunk& c = *r.previous;
    for (std::uint32_t e = c.begin[j]; e < c.begin[j + 1]; ++e)
        if (c.terms[e].component == r.replaced) return false;
    const double floor = c.best[j] + kNegligibleLog - kReplaySlack;
    for (const std::uint32_t i : r.fresh)
        if (log_weighted_density_bound(prepared[i], x) >= floor) return false;
    return true;
}

// Pruning by cells: the points are binned into cells of at least kCellM, and each cell lists
// the components that can reach eq. 4's denominator at one of its points. A component is left
// out of a cell when an upper bound of its log density over the cell's box (the box of the
// cell's points) lies more than 27.6 + kCellSlack nats below a lower bound of the best term at
// every point of the cell (the term of one component, the "anchor", at each point, whose
// minimum over the cell's points is taken). At such a point its term exp(l_i - best) is
// under exp(-27.6) with a nat to spare for rounding: the E-step's flag drops it and it is not
// the best, so listing only the others (in index order) gives the same sums bit for bit.
// 0.5 m: fewest instructions per office build of 0.25, 0.35, 0.5 and 1 m (callgrind).
constexpr double kCellM = 0.5;
constexpr double kCellSlack = 1.0;
// Fewer components than this are all evaluated: the cells' bounds would cost more.
constexpr std::size_t kCellMinComponents = 8;
// Up to this many components are evaluated one by one, not through the array loop, whose
// call and padding cost more than two or three densities.
constexpr std::size_t kScalarComponents = 3;

PointCells point_cells(std::span<const Eigen::Vector3d> points) {
    PointCells pc;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (const Eigen::Vector3d& x : points) {
        lo = lo.cwiseMin(x);
        hi = hi.cwiseMax(x);
    }
    if (points.empty() || !(hi - lo).allFinite()) return pc;  // no cells: nothing is pruned
    // A dense grid of at most 4 cells per point: coarser cells where the points are spread out.
    double size = kCellM;
    std::array<std::size_t, 3> dims{};
    const double cap = 4.0 * static_cast<double>(points.size()) + 64;
    for (;;) {
        double count = 1;
        for (int a = 0; a < 3; ++a) {
            dims[a] = static_cast<std::size_t>((hi[a] - lo[a]) / size) + 1;
            count *= static_cast<double>(dims[a]);
        }
        if (count <= cap) break;
        size *= 2;
    }
    std::vector<std::uint32_t> id(dims[0] * dims[1] * dims[2], UINT32_MAX);
    pc.cell_of.resize(points.size());
    for (std::size_t t = 0; t < points.size(); ++t) {
        std::size_t key = 0;
        for (int a = 2; a >= 0; --a) {
            const auto c =
                std::min(dims[a] - 1, static_cast<std::size_t>((points[t][a] - lo[a]) / size));
            key = key * dims[a] + c;
        }
        if (id[key] == UINT32_MAX) {
            id[key] = static_cast<std::uint32_t>(pc.lo.size());
            pc.lo.push_back(points[t]);
            pc.hi.push_back(points[t]);
        }
        const std::uint32_t c = id[key];
        pc.cell_of[t] = c;
        pc.lo[c] = pc.lo[c].cwiseMin(points[t]);
        pc.hi[c] = pc.hi[c].cwiseMax(points[t]);
    }
    return pc;
}

// Per cell, the components it lists ([begin[c], begin[c + 1]) of `arrays` and `index`).
struct CellCandidates {
    std::vector<std::uint32_t> begin;
    std::vector<std::uint32_t> index;  // component indices, increasing within a cell
    PreparedArrays arrays;
};

// The least and the largest of y^2 over y in [centre - radius, centre + radius].
inline void square_range(double centre, double radius, double& lo, double& hi) {
    const double a = std::abs(centre);
    const double gap = std::max(0.0, a - radius);
    lo = gap * gap;
    hi = (a + radius) * (a + radius);
}

// Bounds of log(pi_i phi(x | theta_i)) over a box, from intervals of the whitened coordinates
// y = L^-1 (x - mu): each y_k is linear in x, so over the box it lies in centre +- radius, and
// |y|^2 lies between the sums of the least and the largest squares.
__attribute__((target_clones("avx", "default"))) void box_bounds(const PreparedArrays& a,
                                                                 const Eigen::Vector3d& lo,
                                                                 const Eigen::Vector3d& hi,
                                                                 double* __restrict upper,
                                                                 double* __restrict lower) {
    const double cx = 0.5 * (lo.x() + hi.x()), cy = 0.5 * (lo.y() + hi.y()),
                 cz = 0.5 * (lo.z() + hi.z());
    const double rx = 0.5 * (hi.x() - lo.x()), ry = 0.5 * (hi.y() - lo.y()),
                 rz = 0.5 * (hi.z() - lo.z());
    const double *mx = a.mx.data(), *my = a.my.data(), *mz = a.mz.data();
    const double *w00 = a.w00.data(), *w10 = a.w10.data(), *w11 = a.w11.data();
    const double *w20 = a.w20.data(), *w21 = a.w21.data(), *w22 = a.w22.data();
    const double* log_scale = a.log_scale.data();
    for (std::size_t i = 0; i < a.size(); ++i) {
        const double dx = cx - mx[i], dy = cy - my[i], dz = cz - mz[i];
        double lo0, hi0, lo1, hi1, lo2, hi2;
        square_range(w00[i] * dx, std::abs(w00[i]) * rx, lo0, hi0);
        square_range(w10[i] * dx + w11[i] * dy, std::abs(w10[i]) * rx + std::abs(w11[i]) * ry, lo1,
                     hi1);
        square_range(w20[i] * dx + w21[i] * dy + w22[i] * dz,
                     std::abs(w20[i]) * rx + std::abs(w21[i]) * ry + std::abs(w22[i]) * rz, lo2,
                     hi2);
        upper[i] = log_scale[i] - 0.5 * (lo0 + lo1 + lo2);
        lower[i] = log_scale[i] - 0.5 * (hi0 + hi1 + hi2);
    }
}

// A list entry that is no component: its term is -inf, never the best nor in the denominator.
constexpr std::uint32_t kPadding = UINT32_MAX;

void gather(const std::vector<double>& from,
            const std::vector<std::uint32_t>& index,
            double padding,
            std::vector<double>& to) {
    to.resize(index.size());
    for (std::size_t e = 0; e < index.size(); ++e)
        to[e] = index[e] == kPadding ? padding : from[index[e]];
}

// Pads the last list to whole groups of four: the density loop then runs its vector steps only.
void pad_list(CellCandidates& lists) {
    while ((lists.index.size() - lists.begin.back()) % 4 != 0) lists.index.push_back(kPadding);
    lists.begin.push_back(static_cast<std::uint32_t>(lists.index.size()));
}

void gather_lists(const PreparedArrays& arrays, CellCandidates& lists) {
    PreparedArrays& g = lists.arrays;
    gather(arrays.mx, lists.index, 0.0, g.mx);
    gather(arrays.my, lists.index, 0.0, g.my);
    gather(arrays.mz, lists.index, 0.0, g.mz);
    gather(arrays.w00, lists.index, 0.0, g.w00);
    gather(arrays.w10, lists.index, 0.0, g.w10);
    gather(arrays.w11, lists.index, 0.0, g.w11);
    gather(arrays.w20, lists.index, 0.0, g.w20);
    gather(arrays.w21, lists.index, 0.0, g.w21);
    gather(arrays.w22, lists.index, 0.0, g.w22);
    gather(arrays.log_scale, lists.index, -std::numeric_limits<double>::infinity(), g.log_scale);
}

// One list of every component (no pruning), for every point.
CellCandidates one_list(const PreparedArrays& arrays) {
    CellCandidates out;
    out.begin.assign(1, 0);
    for (std::size_t i = 0; i < arrays.size(); ++i)
        out.index.push_back(static_cast<std::uint32_t>(i));
    pad_list(out);
    gather_lists(arrays, out);
    return out;
}

CellCandidates cell_candidates(std::span<const Eigen::Vector3d> points,
                               const PointCells& pc,
                               const std::vector<Prepared>& prepared,
                               const PreparedArrays& arrays) {
    const std::size_t cells = pc.lo.size(), k = arrays.size();
    std::vector<double> upper(cells * k), lower(k);
    std::vector<std::uint32_t> anchor(cells);
    for (std::size_t c = 0; c < cells; ++c) {
        box_bounds(arrays, pc.lo[c], pc.hi[c], &upper[c * k], lower.data());
        anchor[c] = static_cast<std::uint32_t>(std::max_element(lower.begin(), lower.end()) -
                                               lower.begin());
    }
    // The best term at a point is at least its anchor's.
    std::vector<double> floor(cells, std::numeric_limits<double>::infinity());
    for (std::size_t t = 0; t < points.size(); ++t) {
        const std::uint32_t c = pc.cell_of[t];
        floor[c] = std::min(floor[c], log_weighted_density(prepared[anchor[c]], points[t]));
    }
    CellCandidates out;
    out.begin.assign(1, 0);
    out.begin.reserve(cells + 1);
    out.index.reserve(cells * 16);
    for (std::size_t c = 0; c < cells; ++c) {
        const double keep = floor[c] + kNegligibleLog - kCellSlack;
        for (std::size_t i = 0; i < k; ++i)
            if (upper[c * k + i] >= keep) out.index.push_back(static_cast<std::uint32_t>(i));
        pad_list(out);
    }
    gather_lists(arrays, out);
    return out;
}

void expect_chunk(std::span<const Eigen::Vector3d> points,
                  const std::vector<Prepared>& prepared,
                  std::span<const double> point_term,
                  std::size_t begin,
                  std::size_t end,
                  const ChunkReplay& replay,
                  const CellCandidates& lists,
                  const std::uint32_t* cell_of,
                  ChunkSums& out,
                  std::uint32_t* owner,
                  PointTerms::Chunk* keep) {
    const std::size_t k = prepared.size();
    out.moments.assign(k, Moments{});
    out.log_likelihood = 0;
    out.replayed = 0;
    out.evaluated = 0;
    if (keep) {
        keep->begin.assign(1, 0);
        keep->begin.reserve(end - begin + 1);
        keep->terms.clear();
        keep->terms.reserve(4 * (end - begin));  // about 3 per point on the office
        keep->best.clear();
        keep->best.reserve(end - begin);
        keep->log_likelihood.clear();
        keep->log_likelihood.reserve(end - begin);
    }
    std::vector<double> l(k + 3);            // a list holds at most k, padded to four
    std::vector<std::uint32_t> kept(k + 3);  // the list entries in eq. 4's denominator
    for (std::size_t t = begin; t < end; ++t) {
        const Eigen::Vector3d& x = points[t];
        const std::size_t j = t - begin;
        if (replay.previous && replayable(replay, prepared, x, j)) {
            // The same terms in the same order as evaluating them again would give.
            const PointTerms::Chunk& c = *replay.previous;
            ++out.replayed;
            out.log_likelihood += c.log_likelihood[j];
            for (std::uint32_t e = c.begin[j]; e < c.begin[j + 1]; ++e) {
                const PointTerms::Term& term = c.terms[e];
                if (term.posterior >= 0)
                    add_point(out.moments[term.component], term.posterior,
                              x - prepared[term.component].mean);
            }
            const std::uint32_t best_i = replay.owner[t];
            out.moments[best_i].hard += 1;
            owner[t] = best_i;
            if (!point_term.empty()) out.moments[best_i].hard_term += point_term[t];
            if (keep) {
                keep->terms.insert(keep->terms.end(), c.terms.begin() + c.begin[j],
                                   c.terms.begin() + c.begin[j + 1]);
                keep->begin.push_back(static_cast<std::uint32_t>(keep->terms.size()));
                keep->best.push_back(c.best[j]);
                keep->log_likelihood.push_back(c.log_likelihood[j]);
            }
            continue;
        }
        // l[j] is the term of component index[j], in the point's cell's list (or the one list).
        const std::uint32_t c = cell_of ? cell_of[t] : 0;
        const std::uint32_t first = lists.begin[c];
        const std::uint32_t* index = lists.index.data() + first;
        std::size_t listed, best_e = 0;
        if (k <= kScalarComponents) {  // the partial EM's two halves: no call, no padding
            listed = k;
            for (std::size_t i = 0; i < k; ++i) {
                l[i] = log_weighted_density(prepared[i], x);  // the same value bit for bit
                if (l[i] > l[best_e]) best_e = i;
            }
        } else {
            listed = lists.begin[c + 1] - first;
            best_e = log_weighted_densities(lists.arrays, first, first + listed, x, l.data());
        }
        out.evaluated += listed;
        const std::size_t best_i = index[best_e];
        const double best = l[best_e];
        // log-sum-exp about the largest term: that term is exp(0) = 1, so the sum is >= 1. l
        // then holds exp(l_i - best), which divided by the sum is the posterior (eq. 4). Terms
        // under exp(-27.6) are taken as 0: `kept` lists the others, in index order (a
        // padding entry, -inf, never passes).
        std::size_t n = 0;
        for (std::size_t j = 0; j < listed; ++j) {
            kept[n] = static_cast<std::uint32_t>(j);
            n += l[j] - best > kNegligibleLog ? 1 : 0;
        }
        double sum = 0;
        for (std::size_t e = 0; e < n; ++e) {
            const std::uint32_t j = kept[e];
            l[j] = j == best_e ? 1.0 : std::exp(l[j] - best);  // exp(0) is exactly 1
            sum += l[j];
        }
        const double point_log_likelihood = best + std::log(sum);
        out.log_likelihood += point_log_likelihood;
        const double negligible = kNegligible * sum;
        for (std::size_t e = 0; e < n; ++e) {
            const std::uint32_t j = kept[e], i = index[j];
            const double posterior = l[j] > negligible ? l[j] / sum : -1;
            if (posterior >= 0) add_point(out.moments[i], posterior, x - prepared[i].mean);
            if (keep) keep->terms.push_back({i, posterior});
        }
        out.moments[best_i].hard += 1;
        owner[t] = static_cast<std::uint32_t>(best_i);
        if (!point_term.empty()) out.moments[best_i].hard_term += point_term[t];
        if (keep) {
            keep->begin.push_back(static_cast<std::uint32_t>(keep->terms.size()));
            keep->best.push_back(best);
            keep->log_likelihood.push_back(point_log_likelihood);
        }
    }
}

// The components of `mixture` that are new against replay.previous.
std::vector<std::uint32_t> fresh_components(const Replay& replay, std::size_t k) {
    std::vector<std::uint32_t> fresh;
    const std::size_t before = replay.previous->moments.size();
    if (replay.replaced < before) fresh.push_back(static_cast<std::uint32_t>(replay.replaced));
    for (std::size_t i = before; i < k; ++i) fresh.push_back(static_cast<std::uint32_t>(i));
    return fresh;
}

}  // namespace

bool expectation(std::span<const Eigen::Vector3d> points,
                 const Mixture& mixture,
                 std::span<const double> point_term,
                 int threads,
                 Statistics& out,
                 const Replay& replay) {
    std::vector<Prepared> prepared;
    if (mixture.empty() || !prepare(mixture, prepared)) return false;
    const PreparedArrays arrays = as_arrays(prepared);
    const std::size_t chunks = (points.size() + kChunkPoints - 1) / kChunkPoints;
    std::vector<ChunkSums> sums(chunks);
    out.owner.resize(points.size());
    const bool can_replay = replay.previous != nullptr &&
                            replay.previous->terms.chunks.size() == chunks &&
                            replay.previous->owner.size() == points.size() &&
                            replay.previous->moments.size() <= mixture.size();
    const std::vector<std::uint32_t> fresh =
        can_replay ? fresh_components(replay, mixture.size()) : std::vector<std::uint32_t>{};
    out.terms.chunks.resize(replay.keep_terms ? chunks : 0);
    CellCandidates lists;
    out.cells = replay.cells ? replay.cells : replay.previous ? replay.previous->cells : nullptr;
    if (out.cells && out.cells->cell_of.size() != points.size()) out.cells = nullptr;
    bool by_cells = replay.prune_by_cells && mixture.size() >= kCellMinComponents;
    if (by_cells && !out.cells) out.cells = std::make_shared<const PointCells>(point_cells(points));
    if (by_cells && out.cells->cell_of.size() != points.size()) by_cells = false;  // no cells
    if (by_cells) {
        lists = cell_candidates(points, *out.cells, prepared, arrays);
    } else {
        lists = one_list(arrays);
    }
    const std::uint32_t* cell_of = by_cells ? out.cells->cell_of.data() : nullptr;
    parallel_for_chunks(
        chunks, threads,
        [&](std::size_t first, std::size_t last) {
            for (std::size_t c = first; c < last; ++c) {
                ChunkReplay r;
                if (can_replay) {
                    r.previous = &replay.previous->terms.chunks[c];
                    r.owner = replay.previous->owner.data();
                    r.replaced = static_cast<std::uint32_t>(replay.replaced);
                    r.fresh = fresh;
                }
                expect_chunk(points, prepared, point_term, c * kChunkPoints,
                             std::min(points.size(), (c + 1) * kChunkPoints), r, lists, cell_of,
                             sums[c], out.owner.data(),
                             replay.keep_terms ? &out.terms.chunks[c] : nullptr);
            }
        },
        1);
    out.moments.assign(mixture.size(), Moments{});
    out.log_likelihood = 0;
    out.replayed = 0;
    out.evaluated = 0;
    for (const ChunkSums& s : sums) {  // in chunk order: the same sums for any thread count
        out.log_likelihood += s.log_likelihood;
        out.replayed += s.replayed;
        out.evaluated += s.evaluated;
        for (std::size_t i = 0; i < mixture.size(); ++i) add_moments(out.moments[i], s.moments[i]);
    }
    return std::isfinite(out.log_likelihood);
}

Mixture maximisation(const Statistics& stats,
                     const Mixture& mixture,
                     double min_variance_m2,
                     double min_component_points) {
    double kept = 0;
    for (const Moments& m : stats.moments)
        if (m.r >= min_component_points) kept += m.r;
    Mixture next;
    for (std::size_t i = 0; i < mixture.size(); ++i) {
        const Moments& m = stats.moments[i];
        if (m.r < min_component_points) continue;  // lost its points
        Component c;
        c.weight = m.r / kept;
        const Eigen::Vector3d delta = m.s1 / m.r;
        c.mean = mixture[i].mean + delta;
        Eigen::Matrix3d s;
        s << m.s2[0], m.s2[1], m.s2[2], m.s2[1], m.s2[3], m.s2[4], m.s2[2], m.s2[4], m.s2[5];
        c.covariance = regularise(s / m.r - delta * delta.transpose(), min_variance_m2);
        next.push_back(c);
    }
    return next;
}

EmOutcome run_em(std::span<const Eigen::Vector3d> points,
                 Mixture initial,
                 const EmSettings& settings,
                 std::span<const double> point_term,
                 int threads,
                 const Replay& replay) {
    EmOutcome out;
    out.mixture = std::move(initial);
    // The first E-step's terms are the outcome's only when no iteration follows.
    Replay first = replay;
    first.keep_terms = replay.keep_terms && settings.max_iterations == 0;
    if (!expectation(points, out.mixture, point_term, threads, out.stats, first)) return out;
    Replay keep;
    keep.keep_terms = replay.keep_terms;
    keep.prune_by_cells = replay.prune_by_cells;
    const double n = static_cast<double>(points.size());
    for (int it = 0; it < settings.max_iterations; ++it) {
        keep.cells = out.stats.cells;
        Mixture next = maximisation(out.stats, out.mixture, settings.min_variance_m2,
                                    settings.min_component_points);
        Statistics stats;
        if (next.empty() || !expectation(points, next, point_term, threads, stats, keep))
            return out;
        const double gain = stats.log_likelihood - out.stats.log_likelihood;
        const bool same_size = next.size() == out.mixture.size();
        out.mixture = std::move(next);
        out.stats = std::move(stats);
        out.iterations = it + 1;
        // EM never lowers the likelihood; a removed component can, so do not stop on that step.
        if (same_size && gain < settings.tolerance * n) break;
    }
    out.ok = true;
    return out;
}

double log_likelihood(std::span<const Eigen::Vector3d> points,
                      const Mixture& mixture,
                      int threads) {
    Statistics s;
    if (!expectation(points, mixture, {}, threads, s))
        return -std::numeric_limits<double>::infinity();
    return s.log_likelihood;
}

}  // namespace mapdiff::gmm
