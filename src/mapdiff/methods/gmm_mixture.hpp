#pragma once
// gmm-sdp, the mixture itself: a finite mixture of full-covariance 3D Gaussians (Silva Filho,
// Drews-Jr, Botelho, eq. 1 and 2), and the per-component constants every density evaluation
// needs, so the E-step (gmm_em) and detection (gmm_detect) share one kernel.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace mapdiff::gmm {

struct Component {
    double weight = 1.0;                                       // pi_i, the weights sum to 1
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();            // mu_i
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();  // Sigma_i, already regularised
};

using Mixture = std::vector<Component>;

// Component i prepared for evaluation: log(pi_i) + log of eq. 2's normalisation, and the inverse
// of the Cholesky factor L (Sigma = L L^T), so that the squared Mahalanobis distance is
// |L^-1 (x - mu)|^2 with six multiplications and no matrix inverse.
struct Prepared {
    Eigen::Vector3d mean;
    double w00, w10, w11, w20, w21, w22;  // L^-1, lower triangular
    double log_scale;                     // log(pi_i) - 1/2 (d log(2 pi) + log |Sigma_i|)
    double inv_largest;  // 1 / largest eigenvalue: mahalanobis_sq >= |x - mu|^2 * inv_largest
};

// log_weighted_density(p, x) is at most this (the bound above), at a third of the cost.
inline double log_weighted_density_bound(const Prepared& p, const Eigen::Vector3d& x) {
    return p.log_scale - 0.5 * (x - p.mean).squaredNorm() * p.inv_largest;
}

// False when a covariance is not positive definite (callers regularise first).
bool prepare(const Mixture& mixture, std::vector<Prepared>& out);

inline double mahalanobis_sq(const Prepared& p, const Eigen::Vector3d& x) {
    const Eigen::Vector3d d = x - p.mean;
    const double y0 = p.w00 * d.x();
    const double y1 = p.w10 * d.x() + p.w11 * d.y();
    const double y2 = p.w20 * d.x() + p.w21 * d.y() + p.w22 * d.z();
    return y0 * y0 + y1 * y1 + y2 * y2;
}

// log(pi_i phi(x | theta_i)), the numerator of eq. 4 in log space.
inline double log_weighted_density(const Prepared& p, const Eigen::Vector3d& x) {
    return p.log_scale - 0.5 * mahalanobis_sq(p, x);
}

// The prepared components as one array per parameter, so that one loop without branches
// evaluates every component at a point and the compiler vectorises it. On the office reference
// (23 components at a point on average over a build) that takes about a third of the
// instructions of pruning each component by its bound first (callgrind, docs/benchmarks.md):
// the bound kept half of them, and its branches cost more than the densities it saved.
struct PreparedArrays {
    std::vector<double> mx, my, mz, w00, w10, w11, w20, w21, w22, log_scale;
    std::size_t size() const { return log_scale.size(); }
};

PreparedArrays as_arrays(const std::vector<Prepared>& prepared);

// log(pi_i phi(x | theta_i)) of every component into `l`, by the operations of
// log_weighted_density in the same order (the same values bit for bit); returns the index of the
// largest (the first, on a tie).
std::size_t log_weighted_densities(const PreparedArrays& a, const Eigen::Vector3d& x, double* l);

// The same for the components [begin, end) of `a` only: l[j] and the returned index are
// relative to begin (the E-step's per-cell candidate lists, gmm_em.cpp).
std::size_t log_weighted_densities(const PreparedArrays& a,
                                   std::size_t begin,
                                   std::size_t end,
                                   const Eigen::Vector3d& x,
                                   double* l);

// The sample mean and covariance of the finite points (the split-EM's first component), the
// covariance divided by n (maximum likelihood, as the M-step) and regularised.
Component sample_component(std::span<const Eigen::Vector3f> points, double min_variance_m2);

// Sigma + min_variance_m2 I: a component fitted to a flat wall or a line would otherwise be
// singular (no inverse, log |Sigma| = -inf). Adding a floor to every direction keeps each
// component at least that thick, which also stands for the sensor noise the data underestimates.
Eigen::Matrix3d regularise(const Eigen::Matrix3d& covariance, double min_variance_m2);

}  // namespace mapdiff::gmm
