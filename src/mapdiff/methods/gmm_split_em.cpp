#include "mapdiff/methods/gmm_split_em.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "mapdiff/methods/gmm_cost.hpp"
#include "mapdiff/methods/gmm_split.hpp"

namespace mapdiff::gmm {

namespace {

void report(const RunContext& ctx, const SplitEmResult& r, int max_components) {
    char line[96];
    std::snprintf(line, sizeof line, "split-EM: %zu components, cost %.6g", r.mixture.size(),
                  r.cost);
    ctx.report(line, static_cast<double>(r.mixture.size()) / max_components);
}

// Components in order of decreasing split score, those too small to split left out.
std::vector<std::size_t> split_order(const std::vector<double>& scores) {
    std::vector<std::size_t> order;
    for (std::size_t i = 0; i < scores.size(); ++i)
        if (std::isfinite(scores[i])) order.push_back(i);
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return scores[a] > scores[b]; });
    return order;
}

// Component i of `current` split in two (gmm_split.hpp), then refined. Partial EM first (Ueda et
// al. 2000, SMEM): the two halves alone are fitted to the points their parent explained best,
// the rest of the mixture held fixed, which costs a pass over those points only; then EM over
// the whole mixture, which starts close to its optimum and needs few passes. The halves take
// the parent's weight between them.
EmOutcome split_and_refine(std::span<const Eigen::Vector3d> x,
                           const EmOutcome& current,
                           std::size_t i,
                           const SplitEmSettings& settings,
                           std::span<const double> terms,
                           int threads) {
    std::vector<Eigen::Vector3d> own;
    for (std::size_t t = 0; t < x.size(); ++t)
        if (current.stats.owner[t] == i) own.push_back(x[t]);
    Component parent = current.mixture[i];
    const double weight = parent.weight;
    parent.weight = 1;
    EmOutcome local = run_em(own, split_component({parent}, 0), settings.em, {}, threads);
    if (!local.ok || local.mixture.size() != 2) return {};  // a half lost its points
    Mixture next = current.mixture;
    local.mixture[0].weight *= weight;
    local.mixture[1].weight *= weight;
    next[i] = local.mixture[0];
    next.push_back(local.mixture[1]);
    EmSettings full = settings.em;
    full.max_iterations = settings.full_em_iterations;
    // Only the points the halves (or their parent) reach are evaluated in the first E-step.
    Replay replay;
    replay.previous = &current.stats;
    replay.replaced = i;
    replay.keep_terms = true;
    EmOutcome out = run_em(x, std::move(next), full, terms, threads, replay);
    out.iterations += local.iterations;
    return out;
}

}  // namespace

Expected<SplitEmResult> split_em(std::span<const Eigen::Vector3f> points,
                                 const SplitEmSettings& settings,
                                 const RunContext& ctx) {
    std::vector<Eigen::Vector3f> finite;
    finite.reserve(points.size());
    for (const auto& p : points)
        if (p.allFinite()) finite.push_back(p);
    const double min_points = settings.em.min_component_points;
    if (static_cast<double>(finite.size()) < 2 * min_points)
        return make_error(std::string("too few points for a Gaussian mixture (")
                              .append(std::to_string(finite.size()))
                              .append(")"));
    std::vector<Eigen::Vector3d> x(finite.size());
    for (std::size_t t = 0; t < x.size(); ++t) x[t] = finite[t].cast<double>();
    const double n = static_cast<double>(x.size());
    const std::vector<double> terms =
        entropy_terms(finite, settings.entropy_neighbours, ctx.threads);

    SplitEmResult best;
    Replay keep;
    keep.keep_terms = true;  // for the first split's replay
    EmOutcome current = run_em(x, {sample_component(finite, settings.em.min_variance_m2)},
                               settings.em, terms, ctx.threads, keep);
    if (!current.ok) return make_error("the points have no finite covariance");
    best.em_iterations = current.iterations;
    best.mixture = current.mixture;
    best.log_likelihood = current.stats.log_likelihood;
    best.cost = mdl_cost(best.log_likelihood, best.mixture, n);
    best.accepted_costs.push_back(best.cost);
    report(ctx, best, settings.max_components);

    // Each split needs two children with min_points each.
    const auto splittable = static_cast<std::size_t>(2 * min_points);
    while (static_cast<int>(best.mixture.size()) < settings.max_components) {
        const std::vector<std::size_t> order = split_order(split_scores(
            current.mixture, current.stats, x.size(), splittable, settings.split_by_mass));
        bool improved = false;
        const std::size_t tries =
            std::min<std::size_t>(order.size(), static_cast<std::size_t>(settings.split_attempts));
        for (std::size_t a = 0; a < tries && !improved; ++a) {
            EmOutcome trial = split_and_refine(x, current, order[a], settings, terms, ctx.threads);
            best.em_iterations += trial.iterations;
            if (!trial.ok) continue;
            const double cost = mdl_cost(trial.stats.log_likelihood, trial.mixture, n);
            if (cost > best.cost) {
                current = std::move(trial);
                best.mixture = current.mixture;
                best.log_likelihood = current.stats.log_likelihood;
                best.cost = cost;
                best.accepted_costs.push_back(cost);
                improved = true;
            }
        }
        report(ctx, best, settings.max_components);
        if (!improved) break;
    }
    return best;
}

}  // namespace mapdiff::gmm
