#include "mapdiff/methods/gmm_split.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/core/kdtree.hpp"
#include "mapdiff/core/parallel.hpp"

namespace mapdiff::gmm {

double digamma(std::size_t n) {
    constexpr double euler_gamma = 0.57721566490153286;
    if (n < 64) {
        double h = -euler_gamma;
        for (std::size_t j = 1; j < n; ++j) h += 1.0 / static_cast<double>(j);
        return h;
    }
    // Asymptotic series: its error is below 1/(252 n^6), far under double's resolution here.
    const double x = static_cast<double>(n), x2 = x * x;
    return std::log(x) - 1 / (2 * x) - 1 / (12 * x2) + 1 / (120 * x2 * x2) -
           1 / (252 * x2 * x2 * x2);
}

double ideal_entropy(const Eigen::Matrix3d& covariance) {
    const double two_pi_e = 2 * std::numbers::pi * std::numbers::e;
    return 0.5 * (3 * std::log(two_pi_e) + std::log(covariance.determinant()));
}

std::vector<double> entropy_terms(std::span<const Eigen::Vector3f> points,
                                  int neighbours,
                                  int threads) {
    const std::size_t n = points.size();
    std::vector<double> terms(n, 0.0);
    if (n < 2) return terms;
    const std::size_t k = std::min<std::size_t>(static_cast<std::size_t>(neighbours), n - 1);
    const double constant =
        digamma(n) - digamma(k) + std::log(4.0 / 3.0 * std::numbers::pi);  // log V_3
    const KdTree tree(points, 16, threads);
    parallel_for_chunks(n, threads, [&](std::size_t begin, std::size_t end) {
        std::vector<Neighbor> found;
        for (std::size_t t = begin; t < end; ++t) {
            tree.knn(points[t], k + 1, found);  // the point itself comes first
            const double rho =
                std::max(1e-9, std::sqrt(static_cast<double>(found.back().distance_sq)));
            terms[t] = constant + 3 * std::log(rho);
        }
    });
    return terms;
}

std::vector<double> entropy_gaps(const Mixture& mixture,
                                 const Statistics& stats,
                                 std::size_t points,
                                 std::size_t min_points) {
    std::vector<double> gaps(mixture.size(), -std::numeric_limits<double>::infinity());
    for (std::size_t i = 0; i < mixture.size(); ++i) {
        const Moments& m = stats.moments[i];
        if (m.hard < std::max<std::size_t>(min_points, 1)) continue;
        const double own = static_cast<double>(m.hard);
        const double real = m.hard_term / own + std::log(own / static_cast<double>(points));
        gaps[i] = ideal_entropy(mixture[i].covariance) - real;
    }
    return gaps;
}

std::vector<double> split_scores(const Mixture& mixture,
                                 const Statistics& stats,
                                 std::size_t points,
                                 std::size_t min_points,
                                 bool by_mass) {
    std::vector<double> scores = entropy_gaps(mixture, stats, points, min_points);
    if (by_mass)
        for (std::size_t i = 0; i < scores.size(); ++i)
            if (std::isfinite(scores[i])) scores[i] *= static_cast<double>(stats.moments[i].hard);
    return scores;
}

Mixture split_component(const Mixture& mixture, std::size_t i) {
    const Component& c = mixture[i];
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(c.covariance);
    const double lambda = eig.eigenvalues()(2);  // ascending: the largest is last
    const Eigen::Vector3d v = eig.eigenvectors().col(2);
    Component a = c, b = c;
    a.weight = b.weight = c.weight / 2;
    a.mean = c.mean + std::sqrt(lambda) * v;
    b.mean = c.mean - std::sqrt(lambda) * v;
    a.covariance = b.covariance = c.covariance / 4;
    Mixture out = mixture;
    out[i] = a;
    out.push_back(b);
    return out;
}

}  // namespace mapdiff::gmm
