#pragma once
// gmm-sdp, the split step of split-EM (Silva Filho et al., Section IV-C, eq. 8 to 11; Drews-Jr et
// al.): which component represents its points worst, and how it is cut in two.
//
// Which: a Gaussian has the largest entropy of all densities with its covariance, so the gap
//     Sp_i = H_ideal_i - H_i,   H_ideal_i = 1/2 log((2 pi e)^d |Sigma_i|)          (eq. 9, 11)
// between the ideal entropy and the real entropy H_i of the component's points (eq. 8, 10) is
// >= 0, and large when the points are far from Gaussian (two walls, a wall and a desk). The
// component with the largest gap is split. Reading of eq. 10: evaluated with phi(x | theta_i)
// itself, -(1/N_i) sum_t log phi(x_t | theta_i) over the posterior-weighted points is exactly
// H_ideal_i after an M-step (the weighted mean Mahalanobis distance is d), so it cannot rank
// components; the real entropy of eq. 8 needs the points' own density. We estimate it without a
// model (Kozachenko and Leonenko 1987): with rho_t the distance from x_t to its K-th nearest
// neighbour among all N points, -log p(x_t) ~= psi(N) - psi(K) + log V_d + d log rho_t
// (V_d the unit ball's volume), and the density of component i's own points (those it explains
// best, N_i of them) is p(x) / (N_i / N), so
//     H_i = (1/N_i) sum_{t in i} [psi(N) - psi(K) + log V_d + d log rho_t] + log(N_i / N).
// The text's step 2 says "lowest Sp_i" where the paragraph before says the highest rate is
// split; we split the highest gap, the one consistent with the entropy bound.
//
// Which, by mass (ours, `split_by_mass`, gmm-sdp's default; not in the paper): Sp_i is nats per
// point, so a component of 20 scattered points can outrank a wall of 5,000 whose points are a
// little less Gaussian. N_i Sp_i is what modelling component i's own N_i points by their real
// density instead of phi(x | theta_i) would add to eq. 3's log-likelihood, the most that
// splitting i can gain on eq. 6's first term; ranking by it splits the components whose misfit
// costs the mixture most. On the simulated office the per-point ranking leaves components of 20
// to 40 points fitted to stray mixed pixels in free space, which then explain new objects there,
// and which of them appear changes with any few points left out (docs/reproduction.md, Office).
// Ranked by mass, eq. 6 keeps rising past max_components on most clouds, so the cap, not the
// cost, ends split-EM. (The 21.8 % of the real room scan it once flagged new was the scanner's
// own base, 0.1 to 0.2 m from the scan's sensor: min_range_m; docs/reproduction.md.)
//
// How: along the eigenvector v of the largest eigenvalue lambda of Sigma_i,
//     pi' = pi_i / 2,  mu' = mu_i +- sqrt(lambda) v,  Sigma' = Sigma_i / 4.

#include <Eigen/Core>
#include <span>
#include <vector>

#include "mapdiff/methods/gmm_em.hpp"
#include "mapdiff/methods/gmm_mixture.hpp"

namespace mapdiff::gmm {

// Eq. 9 / 11.
double ideal_entropy(const Eigen::Matrix3d& covariance);

// psi(N) - psi(K) + log V_3 + 3 log rho_t for every point (the Kozachenko-Leonenko term above),
// rho_t its distance to its K-th nearest other point (at least 1e-9 m). Summed per component by
// the E-step as Moments::hard_term.
std::vector<double> entropy_terms(std::span<const Eigen::Vector3f> points,
                                  int neighbours,
                                  int threads);

// Sp_i for each component from an E-step run with entropy_terms as point_term; components that
// explain fewer than `min_points` points best get -inf (too few to estimate, and to split).
std::vector<double> entropy_gaps(const Mixture& mixture,
                                 const Statistics& stats,
                                 std::size_t points,
                                 std::size_t min_points);

// The score split-EM ranks components by: Sp_i (by_mass false, the paper) or N_i Sp_i, with N_i
// the points the component explains best (Moments::hard); -inf where entropy_gaps gives it.
std::vector<double> split_scores(const Mixture& mixture,
                                 const Statistics& stats,
                                 std::size_t points,
                                 std::size_t min_points,
                                 bool by_mass);

// The mixture with component i replaced by its two halves (in place of i, then appended).
Mixture split_component(const Mixture& mixture, std::size_t i);

// The digamma function at a positive integer (psi(1) = -Euler's gamma).
double digamma(std::size_t n);

}  // namespace mapdiff::gmm
