#pragma once
// gmm-sdp, the split-EM loop (Silva Filho et al., Section IV-C; Drews-Jr et al.):
//  1. one Gaussian, the sample mean and covariance; EM; its cost C (eq. 6);
//  2. split the component with the largest entropy gap (gmm_split.hpp; with `split_by_mass`,
//     the gap times the component's points), EM (partial EM on the split component's points,
//     then over the whole mixture), cost of the k + 1 mixture;
//  3. if that cost is not higher, stop and keep the best mixture so far; else go back to 2.
// `split_attempts` > 1 lets step 3 try the next worst components (in order of score) before it
// stops: with one attempt, as in the paper, a single split that EM cannot use ends the search.
// No random numbers are used: the result depends only on the points (and not on the thread
// count, see gmm_em.hpp).

#include <Eigen/Core>
#include <span>
#include <vector>

#include "mapdiff/core/context.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/methods/gmm_em.hpp"
#include "mapdiff/methods/gmm_mixture.hpp"

namespace mapdiff::gmm {

struct SplitEmSettings {
    EmSettings em;
    int max_components = 64;
    int split_attempts = 1;
    // Rank by N_i Sp_i (gmm_split.hpp; gmm-sdp's default); false: Sp_i, as the paper.
    bool split_by_mass = true;
    int entropy_neighbours = 4;  // K of the entropy estimate
    int full_em_iterations = 1;  // whole-mixture EM passes after each split's partial EM
};

struct SplitEmResult {
    Mixture mixture;
    double cost = 0;  // eq. 6 of `mixture`
    double log_likelihood = 0;
    int em_iterations = 0;               // over every EM run, rejected splits included
    std::vector<double> accepted_costs;  // cost after each accepted step, from k = 1
};

// `points` are the (pre-processed) finite points. Progress: ctx.report with the stage
// "split-EM: k components, cost C" and the fraction k / max_components.
Expected<SplitEmResult> split_em(std::span<const Eigen::Vector3f> points,
                                 const SplitEmSettings& settings,
                                 const RunContext& ctx);

}  // namespace mapdiff::gmm
