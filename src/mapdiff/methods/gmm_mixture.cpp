#include "mapdiff/methods/gmm_mixture.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

namespace mapdiff::gmm {

bool prepare(const Mixture& mixture, std::vector<Prepared>& out) {
    out.clear();
    out.reserve(mixture.size());
    const double log_2pi = std::log(2 * std::numbers::pi);
    for (const Component& c : mixture) {
        const Eigen::LLT<Eigen::Matrix3d> llt(c.covariance);
        if (llt.info() != Eigen::Success || !(c.weight > 0)) return false;
        const Eigen::Matrix3d l = llt.matrixL();
        if (!(l.diagonal().minCoeff() > 0)) return false;
        const Eigen::Matrix3d w =
            l.triangularView<Eigen::Lower>().solve(Eigen::Matrix3d::Identity());
        const double log_det = 2 * (std::log(l(0, 0)) + std::log(l(1, 1)) + std::log(l(2, 2)));
        Prepared p;
        p.mean = c.mean;
        p.w00 = w(0, 0);
        p.w10 = w(1, 0);
        p.w11 = w(1, 1);
        p.w20 = w(2, 0);
        p.w21 = w(2, 1);
        p.w22 = w(2, 2);
        p.log_scale = std::log(c.weight) - 0.5 * (3 * log_2pi + log_det);
        const double largest =
            Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(c.covariance, Eigen::EigenvaluesOnly)
                .eigenvalues()(2);
        p.inv_largest = 1.0 / largest;
        out.push_back(p);
    }
    return true;
}

std::size_t log_weighted_densities(const std::vector<Prepared>& prepared,
                                   const Eigen::Vector3d& x,
                                   std::size_t guess,
                                   double margin,
                                   double* l,
                                   std::vector<std::uint32_t>& kept) {
    const std::size_t k = prepared.size();
    std::size_t best_i = guess < k ? guess : 0;
    const std::size_t first = best_i;
    double best = log_weighted_density(prepared[best_i], x);
    const double first_l = best;
    kept.clear();
    for (std::size_t i = 0; i < k; ++i) {
        if (i == first) {
            l[i] = first_l;
            kept.push_back(static_cast<std::uint32_t>(i));
            continue;
        }
        if (log_weighted_density_bound(prepared[i], x) < best - margin) {
            l[i] = -std::numeric_limits<double>::infinity();
            continue;
        }
        l[i] = log_weighted_density(prepared[i], x);
        kept.push_back(static_cast<std::uint32_t>(i));
        if (l[i] > best) {
            best = l[i];
            best_i = i;
        }
    }
    return best_i;
}

Eigen::Matrix3d regularise(const Eigen::Matrix3d& covariance, double min_variance_m2) {
    Eigen::Matrix3d s = 0.5 * (covariance + covariance.transpose());  // exactly symmetric
    s.diagonal().array() += min_variance_m2;
    return s;
}

Component sample_component(std::span<const Eigen::Vector3f> points, double min_variance_m2) {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::size_t n = 0;
    for (const auto& p : points)
        if (p.allFinite()) {
            sum += p.cast<double>();
            ++n;
        }
    Component c;
    if (n == 0) return c;
    c.mean = sum / static_cast<double>(n);
    Eigen::Matrix3d s = Eigen::Matrix3d::Zero();
    for (const auto& p : points)
        if (p.allFinite()) {
            const Eigen::Vector3d d = p.cast<double>() - c.mean;
            s += d * d.transpose();
        }
    c.covariance = regularise(s / static_cast<double>(n), min_variance_m2);
    return c;
}

}  // namespace mapdiff::gmm
