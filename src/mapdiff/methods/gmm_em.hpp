#pragma once
// gmm-sdp, expectation-maximisation for a full-covariance 3D mixture (Silva Filho et al., eq. 4
// and 5; Dempster, Laird, Rubin 1977).
//
// E-step (eq. 4): the posterior of component i for point x_t,
//     P(i | x_t) = pi_i phi(x_t | theta_i) / sum_l pi_l phi(x_t | theta_l),
// computed in log space: l_i = log(pi_i phi(x_t | theta_i)) and P = exp(l_i - logsumexp_l l_l), so
// a point far from every component (every phi underflows to 0 in double) still gets finite
// posteriors and a finite log-likelihood term logsumexp_l l_l (eq. 3).
// M-step (eq. 5): pi_i = (1/N) sum_t P(i | x_t), mu_i the posterior-weighted mean, Sigma_i the
// posterior-weighted covariance about the new mean, plus min_variance_m2 on the diagonal
// (gmm_mixture.hpp). The moments are summed about each component's previous mean, which keeps the
// one-pass covariance S2/R - d d^T free of cancellation.
//
// A component whose posteriors sum to fewer than min_component_points points has lost its points:
// it is removed and the other weights renormalised. Below 12 points eq. 6's term
// log(N pi_i / 12) turns negative, so such a component would be rewarded by the cost for
// explaining nothing; removing it (as Figueiredo and Jain annihilate theirs) keeps the count
// honest.
//
// Determinism: the points are cut into fixed chunks of kChunkPoints (whatever the thread count);
// each chunk sums its own moments, and the chunks' sums are added in chunk order. The result is
// the same bit for bit for any thread count.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "mapdiff/methods/gmm_mixture.hpp"

namespace mapdiff::gmm {

inline constexpr std::size_t kChunkPoints = 1024;

// Posterior-weighted moments of one component, about `shift` (its mean when they were summed).
struct Moments {
    double r = 0;                                  // sum_t P(i | x_t)
    Eigen::Vector3d s1 = Eigen::Vector3d::Zero();  // sum_t P (x_t - shift)
    double s2[6] = {0, 0, 0, 0, 0, 0};  // sum_t P (x_t - shift)(x_t - shift)^T: xx xy xz yy yz zz
    std::size_t hard = 0;               // points for which the component has the highest posterior
    double hard_term = 0;               // sum of point_term over those points (see expectation())
};

// What one E-step summed at each point: the components whose term exp(l_i - best) is not 0
// (they make up eq. 4's denominator), their posteriors, the largest l and the point's eq. 3 term.
// Kept per chunk of kChunkPoints, so each chunk writes its own.
struct PointTerms {
    struct Term {
        std::uint32_t component;
        double posterior;  // < 0: in the denominator only (under kNegligible, no moment)
    };
    struct Chunk {
        std::vector<std::uint32_t> begin;  // point j's terms are [begin[j], begin[j + 1])
        std::vector<Term> terms;
        std::vector<double> best;            // max_i l_i
        std::vector<double> log_likelihood;  // best + log sum_i exp(l_i - best)
    };
    std::vector<Chunk> chunks;
};

// The points binned into cells for the E-step's pruning (gmm_em.cpp); computed once per point
// set and handed on to the later E-steps over the same points.
struct PointCells;

struct Statistics {
    std::vector<Moments> moments;             // one per component
    double log_likelihood = 0;                // eq. 3 at the mixture the E-step used
    std::vector<std::uint32_t> owner;         // per point, the component of highest posterior
    PointTerms terms;                         // filled when the E-step was asked to keep them
    std::size_t replayed = 0;                 // points whose terms came from Replay::previous
    std::shared_ptr<const PointCells> cells;  // the cells this E-step pruned by, if any
    std::size_t evaluated = 0;  // densities evaluated (points times listed components, padded)
};

// Lets an E-step reuse an earlier one (`previous`, over the same points) whose mixture had the
// same components at every index below previous->moments.size() except `replaced`; the
// components from that size on are new. A point where neither the replaced component nor a
// new one can reach eq. 4's denominator (the replaced one was not in it, the density bound of
// every new one lies more than the E-step's margin below the point's best) has exactly the
// terms it had, so its sums are replayed, in the same order: the result is the same bit for
// bit as evaluating every density again. After a split only the points near the split
// component are evaluated.
struct Replay {
    const Statistics* previous = nullptr;
    std::size_t replaced = 0;
    bool keep_terms = false;  // fill out.terms (for a later replay)
    // The same points' cells from an earlier E-step (else previous->cells, else binned anew).
    std::shared_ptr<const PointCells> cells;
    bool prune_by_cells = true;  // false: every component at every point (the tests' oracle)
};

// One E-step over `points`: posteriors (eq. 4) and their moments. `point_term`, when not empty,
// holds one value per point summed over each component's hard-assigned points (the split
// criterion's entropy estimate uses it). False when a covariance is not positive definite.
bool expectation(std::span<const Eigen::Vector3d> points,
                 const Mixture& mixture,
                 std::span<const double> point_term,
                 int threads,
                 Statistics& out,
                 const Replay& replay = {});

// One M-step (eq. 5) from an E-step's statistics; drops components under min_component_points.
Mixture maximisation(const Statistics& stats,
                     const Mixture& mixture,
                     double min_variance_m2,
                     double min_component_points);

struct EmSettings {
    int max_iterations = 100;
    double tolerance = 1e-4;  // stop when the log-likelihood gains less than this per point
    double min_variance_m2 = 0.0;
    double min_component_points = 12.0;
};

struct EmOutcome {
    Mixture mixture;
    Statistics stats;  // E-step of `mixture` itself: its log-likelihood and moments
    int iterations = 0;
    bool ok = false;  // false: a covariance broke down or no component kept its points
};

// EM from `initial` until the log-likelihood gain per point drops below the tolerance. The
// first E-step uses `replay` (its `previous` may be null); with replay.keep_terms every E-step
// keeps its terms, so the outcome's stats can serve a later replay.
EmOutcome run_em(std::span<const Eigen::Vector3d> points,
                 Mixture initial,
                 const EmSettings& settings,
                 std::span<const double> point_term,
                 int threads,
                 const Replay& replay = {});

// Eq. 3 alone.
double log_likelihood(std::span<const Eigen::Vector3d> points, const Mixture& mixture, int threads);

}  // namespace mapdiff::gmm
