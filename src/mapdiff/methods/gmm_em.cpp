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

void add_point(Moments& m, double r, const Eigen::Vector3d& d) {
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
};

void expect_chunk(std::span<const Eigen::Vector3d> points,
                  const std::vector<Prepared>& prepared,
                  std::span<const double> point_term,
                  std::size_t begin,
                  std::size_t end,
                  ChunkSums& out,
                  std::uint32_t* owner) {
    const std::size_t k = prepared.size();
    out.moments.assign(k, Moments{});
    out.log_likelihood = 0;
    std::vector<double> l(k);
    std::vector<std::uint32_t> kept;  // the components not pruned at this point
    kept.reserve(k);
    std::size_t guess = 0;
    for (std::size_t t = begin; t < end; ++t) {
        const Eigen::Vector3d& x = points[t];
        // Components pruned by the bound have posteriors below 1e-12: not summed anyway.
        const std::size_t best_i =
            log_weighted_densities(prepared, x, guess, -kNegligibleLog, l.data(), kept);
        guess = best_i;  // consecutive points are usually neighbours
        const double best = l[best_i];
        // log-sum-exp about the largest term: that term is exp(0) = 1, so the sum is >= 1. l
        // then holds exp(l_i - best), which divided by the sum is the posterior (eq. 4). Pruned
        // components would add exactly 0 (their l is below best - 27.6), so only `kept` is
        // summed, in index order as over all.
        double sum = 0;
        for (const std::uint32_t i : kept) {
            l[i] = l[i] - best > kNegligibleLog ? std::exp(l[i] - best) : 0.0;
            sum += l[i];
        }
        out.log_likelihood += best + std::log(sum);
        const double negligible = kNegligible * sum;
        for (const std::uint32_t i : kept)
            if (l[i] > negligible) add_point(out.moments[i], l[i] / sum, x - prepared[i].mean);
        out.moments[best_i].hard += 1;
        owner[t] = static_cast<std::uint32_t>(best_i);
        if (!point_term.empty()) out.moments[best_i].hard_term += point_term[t];
    }
}

}  // namespace

bool expectation(std::span<const Eigen::Vector3d> points,
                 const Mixture& mixture,
                 std::span<const double> point_term,
                 int threads,
                 Statistics& out) {
    std::vector<Prepared> prepared;
    if (mixture.empty() || !prepare(mixture, prepared)) return false;
    const std::size_t chunks = (points.size() + kChunkPoints - 1) / kChunkPoints;
    std::vector<ChunkSums> sums(chunks);
    out.owner.resize(points.size());
    parallel_for_chunks(
        chunks, threads,
        [&](std::size_t first, std::size_t last) {
            for (std::size_t c = first; c < last; ++c)
                expect_chunk(points, prepared, point_term, c * kChunkPoints,
                             std::min(points.size(), (c + 1) * kChunkPoints), sums[c],
                             out.owner.data());
        },
        1);
    out.moments.assign(mixture.size(), Moments{});
    out.log_likelihood = 0;
    for (const ChunkSums& s : sums) {  // in chunk order: the same sums for any thread count
        out.log_likelihood += s.log_likelihood;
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
                 int threads) {
    EmOutcome out;
    out.mixture = std::move(initial);
    if (!expectation(points, out.mixture, point_term, threads, out.stats)) return out;
    const double n = static_cast<double>(points.size());
    for (int it = 0; it < settings.max_iterations; ++it) {
        Mixture next = maximisation(out.stats, out.mixture, settings.min_variance_m2,
                                    settings.min_component_points);
        Statistics stats;
        if (next.empty() || !expectation(points, next, point_term, threads, stats)) return out;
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
