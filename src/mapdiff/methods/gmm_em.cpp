#include "mapdiff/methods/gmm_em.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff::gmm {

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

void expect_chunk(std::span<const Eigen::Vector3d> points,
                  const std::vector<Prepared>& prepared,
                  const PreparedArrays& arrays,
                  std::span<const double> point_term,
                  std::size_t begin,
                  std::size_t end,
                  const ChunkReplay& replay,
                  ChunkSums& out,
                  std::uint32_t* owner,
                  PointTerms::Chunk* keep) {
    const std::size_t k = prepared.size();
    out.moments.assign(k, Moments{});
    out.log_likelihood = 0;
    out.replayed = 0;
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
    std::vector<double> l(k);
    std::vector<std::uint32_t> kept(k);  // the components in eq. 4's denominator at a point
    std::vector<std::uint8_t> flag(kept_flag_bytes(k), 0);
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
        const std::size_t best_i = log_weighted_densities(arrays, x, l.data());
        const double best = l[best_i];
        // log-sum-exp about the largest term: that term is exp(0) = 1, so the sum is >= 1. l
        // then holds exp(l_i - best), which divided by the sum is the posterior (eq. 4). Terms
        // under exp(-27.6) are taken as 0: `kept` lists the others, in index order.
        const std::size_t n =
            indices_above(l.data(), k, best, kNegligibleLog, flag.data(), kept.data());
        double sum = 0;
        for (std::size_t e = 0; e < n; ++e) {
            const std::uint32_t i = kept[e];
            l[i] = std::exp(l[i] - best);
            sum += l[i];
        }
        const double point_log_likelihood = best + std::log(sum);
        out.log_likelihood += point_log_likelihood;
        const double negligible = kNegligible * sum;
        for (std::size_t e = 0; e < n; ++e) {
            const std::uint32_t i = kept[e];
            const double posterior = l[i] > negligible ? l[i] / sum : -1;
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
                expect_chunk(points, prepared, arrays, point_term, c * kChunkPoints,
                             std::min(points.size(), (c + 1) * kChunkPoints), r, sums[c],
                             out.owner.data(), replay.keep_terms ? &out.terms.chunks[c] : nullptr);
            }
        },
        1);
    out.moments.assign(mixture.size(), Moments{});
    out.log_likelihood = 0;
    out.replayed = 0;
    for (const ChunkSums& s : sums) {  // in chunk order: the same sums for any thread count
        out.log_likelihood += s.log_likelihood;
        out.replayed += s.replayed;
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
    const double n = static_cast<double>(points.size());
    for (int it = 0; it < settings.max_iterations; ++it) {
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
