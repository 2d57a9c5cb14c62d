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

PreparedArrays as_arrays(const std::vector<Prepared>& prepared) {
    PreparedArrays a;
    for (const Prepared& p : prepared) {
        a.mx.push_back(p.mean.x());
        a.my.push_back(p.mean.y());
        a.mz.push_back(p.mean.z());
        a.w00.push_back(p.w00);
        a.w10.push_back(p.w10);
        a.w11.push_back(p.w11);
        a.w20.push_back(p.w20);
        a.w21.push_back(p.w21);
        a.w22.push_back(p.w22);
        a.log_scale.push_back(p.log_scale);
    }
    return a;
}

// Also compiled for AVX (chosen at load time where the CPU has it): four doubles per
// instruction instead of SSE2's two. AVX adds no fused multiply-add, so both versions round
// every operation the same way and give the same values.
__attribute__((target_clones("avx", "default"))) std::size_t log_weighted_densities(
    const PreparedArrays& a,
    std::size_t begin,
    std::size_t end,
    const Eigen::Vector3d& x,
    double* __restrict l) {
    const std::size_t k = end - begin;
    const double x0 = x.x(), x1 = x.y(), x2 = x.z();
    const double *mx = a.mx.data() + begin, *my = a.my.data() + begin, *mz = a.mz.data() + begin;
    const double *w00 = a.w00.data() + begin, *w10 = a.w10.data() + begin;
    const double *w11 = a.w11.data() + begin, *w20 = a.w20.data() + begin;
    const double *w21 = a.w21.data() + begin, *w22 = a.w22.data() + begin;
    const double* log_scale = a.log_scale.data() + begin;
    for (std::size_t i = 0; i < k; ++i) {  // mahalanobis_sq and log_weighted_density, inlined
        const double dx = x0 - mx[i], dy = x1 - my[i], dz = x2 - mz[i];
        const double y0 = w00[i] * dx;
        const double y1 = w10[i] * dx + w11[i] * dy;
        const double y2 = w20[i] * dx + w21[i] * dy + w22[i] * dz;
        l[i] = log_scale[i] - 0.5 * (y0 * y0 + y1 * y1 + y2 * y2);
    }
    std::size_t best = 0;
    for (std::size_t i = 1; i < k; ++i)
        if (l[i] > l[best]) best = i;
    return best;
}

std::size_t log_weighted_densities(const PreparedArrays& a, const Eigen::Vector3d& x, double* l) {
    return log_weighted_densities(a, 0, a.size(), x, l);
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
