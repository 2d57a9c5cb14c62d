#include "mapdiff/align/particle_filter.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

namespace mapdiff::align {

namespace {

using State = Eigen::Matrix<double, 6, 1>;  // dx dy dz roll pitch yaw, relative to initial

Eigen::Isometry3d pose_of(const State& s, const Eigen::Isometry3d& initial) {
    // Rotation about the scan's own origin (the sensor), then the offset in the reference frame.
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(s(5), Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(s(4), Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(s(3), Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R * initial.linear();
    T.translation() = initial.translation() + s.head<3>();
    return T;
}

// Tempering beta with an effective sample size of half the particles: w = exp(beta (s - max)).
std::vector<double> tempered_weights(const std::vector<double>& scores) {
    const double top = *std::max_element(scores.begin(), scores.end());
    std::vector<double> w(scores.size());
    auto ess_of = [&](double beta) {
        double sum = 0, sum2 = 0;
        for (std::size_t i = 0; i < scores.size(); ++i) {
            w[i] = std::exp(beta * (scores[i] - top));
            sum += w[i];
            sum2 += w[i] * w[i];
        }
        return sum * sum / sum2 / static_cast<double>(scores.size());
    };
    double lo = -12.0, hi = 12.0;  // log10 beta
    for (int k = 0; k < 40; ++k) {
        const double mid = 0.5 * (lo + hi);
        (ess_of(std::pow(10.0, mid)) > 0.5 ? lo : hi) = mid;
    }
    ess_of(std::pow(10.0, lo));
    return w;
}

// Systematic (low-variance) resampling.
std::vector<State> resample(const std::vector<State>& particles,
                            const std::vector<double>& w,
                            std::mt19937_64& rng) {
    double total = 0;
    for (double x : w) total += x;
    const std::size_t n = particles.size();
    const double step = total / static_cast<double>(n);
    double u = std::uniform_real_distribution<double>(0.0, step)(rng), acc = w[0];
    std::vector<State> out;
    out.reserve(n);
    std::size_t i = 0;
    for (std::size_t k = 0; k < n; ++k, u += step) {
        while (u > acc && i + 1 < n) acc += w[++i];
        out.push_back(particles[i]);
    }
    return out;
}

}  // namespace

PfOutcome particle_filter(const NdtLevel& level,
                          const std::vector<Eigen::Vector3f>& scan_points,
                          const Eigen::Isometry3d& initial,
                          const AlignConfig& cfg,
                          int threads) {
    constexpr double deg = std::numbers::pi / 180.0;
    const State range =
        (State() << cfg.pf_range_xy_m, cfg.pf_range_xy_m, cfg.pf_range_z_m,
         cfg.pf_range_tilt_deg * deg, cfg.pf_range_tilt_deg * deg, cfg.pf_range_yaw_deg * deg)
            .finished();
    std::mt19937_64 rng(static_cast<std::uint64_t>(cfg.seed));
    std::uniform_real_distribution<double> uniform(-1.0, 1.0);
    const auto n = static_cast<std::size_t>(cfg.pf_particles);
    std::vector<State> particles(n, State::Zero());
    for (std::size_t k = 1; k < n; ++k)  // particle 0 stays at the initial pose
        for (int d = 0; d < 6; ++d) particles[k](d) = uniform(rng) * range(d);

    PfOutcome best;
    best.score = -1.0;
    std::vector<double> scores(n);
    std::normal_distribution<double> normal(0.0, 1.0);
    State sigma = range / 3.0;
    for (int it = 0; it < cfg.pf_iterations; ++it) {
        ++best.iterations;
        parallel_for_chunks(
            n, threads,
            [&](std::size_t b, std::size_t e) {
                for (std::size_t k = b; k < e; ++k)
                    scores[k] = ndt_score(level, scan_points, pose_of(particles[k], initial), 1);
            },
            8);
        for (std::size_t k = 0; k < n; ++k)
            if (scores[k] > best.score) {
                best.score = scores[k];
                best.pose = pose_of(particles[k], initial);
            }
        if (it + 1 == cfg.pf_iterations) break;
        particles = resample(particles, tempered_weights(scores), rng);
        sigma *= 0.85;
        for (auto& p : particles)
            for (int d = 0; d < 6; ++d) p(d) += sigma(d) * normal(rng);
    }
    return best;
}

}  // namespace mapdiff::align
