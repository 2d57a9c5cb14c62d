#pragma once
// gmm-sdp, detection: the spatial difference probability of a point against a mixture
// (Silva Filho et al., Section IV-D, eq. 12; Andreasson et al. 2007).
//
// First the component that explains x: the paper finds "the Gaussian that contains the sample"
// with a probability threshold of 0.9. We read that as the posterior of eq. 4: a component
// explains x when P(i | x) > 1 - explain_probability (0.1 for the paper's 0.9). When one
// component has P >= 0.9 it is the only one; where components overlap (no posterior reaches 0.9)
// each that shares the point with at least 0.1 explains it, and the nearest of them (in
// Mahalanobis distance) is used: the mixture explains x if any of its likely parts does.
// Then, with d2 = (x - mu_i)^T Sigma_i^-1 (x - mu_i) to that component,
//     p_diff(x) = 1 - exp(-d2 / 2),
// read from the garbled eq. 12 exactly as ndt-sdp reads it (0 at the mean, 1 far away, the
// normal density's factor 1/2, unnormalised so it does not depend on the component's volume).
// A point is changed when p_diff > threshold (0.9 in the paper: d2 > 2 ln 10 = 4.61). With
// `chi_square`, p_diff = F_chi2_3(d2) instead (as ndt-sdp's probability=chi2): the share of the
// component's own points, were it exact, nearer than x.
// The most probable component always explains x, even where many overlap and no posterior
// reaches 1 - explain_probability.
//
// Reach: only components with d2(x) <= reach_d2 take part (posteriors are normalised over
// them); a point that none reaches gets p_diff = 1. A component farther than that could only
// make x changed (its d2 is above any threshold under the reach), and its share of the posterior
// is below exp(-reach_d2 / 2) times its density's scale. With the reach, a spatial index over the
// components' ellipsoids gives each point a short list of candidates instead of all of them,
// which is what makes detection cost independent of the number of components.

#include <Eigen/Core>
#include <memory>
#include <span>
#include <vector>

#include "mapdiff/methods/gmm_mixture.hpp"

namespace mapdiff::gmm {

struct ScoreSettings {
    double explain_probability = 0.9;
    bool chi_square = true;
    int threads = 0;
};

// The d2 at which p_diff equals `threshold` (chi-square: F_chi2_3^-1, else -2 ln(1 - threshold)).
double threshold_d2(double threshold, bool chi_square);

// The reach for a threshold: its d2 plus max(its d2, 16), so that a component left out weighs
// below exp(-8) of one at the threshold.
double reach_for(double threshold_d2);

// The mixture prepared for scoring: its components listed per cell of a grid by where their
// ellipsoid d2 <= reach_d2 may lie. Built once per mixture and reach (a model keeps one).
class ScoreIndex;
std::shared_ptr<const ScoreIndex> make_score_index(const Mixture& mixture, double reach_d2);
double reach_of(const ScoreIndex& index);

// p_diff for every query point, NaN for non-finite ones (every point NaN for an empty or
// degenerate mixture).
std::vector<float> difference_probability(const ScoreIndex& index,
                                          std::span<const Eigen::Vector3f> queries,
                                          const ScoreSettings& settings);

}  // namespace mapdiff::gmm
