#include "mapdiff/align/ndt_registration.hpp"

#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>

#include "mapdiff/align/degeneracy.hpp"

namespace mapdiff::align {

namespace {

const std::array<VoxelKey, 7>& direct7() {
    static const std::array<VoxelKey, 7> k{
        {{0, 0, 0}, {1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}}};
    return k;
}

// One point's score against one cell, adding its gradient and Hessian (eq. 6.12, 6.13). The
// point Jacobian for delta = (omega, v) is [-[q]x, I]; its second derivative in omega is
// d2q/dw_i dw_j = (e_j q_i + e_i q_j) / 2 - delta_ij q (the counterpart of eq. 6.20-6.21).
double add_point(
    const NdtCell& cell, double d1, double d2, const Eigen::Vector3d& q, LinearSystem* sys) {
    const Eigen::Vector3d x = q - cell.mean;
    const Eigen::Vector3d Ax = cell.inverse * x;
    const double m = x.dot(Ax);
    if (m > 100.0) return 0.0;
    const double e = std::exp(-0.5 * d2 * m);
    const double score = -d1 * e;  // eq. 6.9
    if (!sys) return score;
    Eigen::Matrix<double, 3, 6> J;
    J.leftCols<3>() << 0, q.z(), -q.y(), -q.z(), 0, q.x(), q.y(), -q.x(), 0;
    J.rightCols<3>().setIdentity();
    const Vector6d xAJ = J.transpose() * Ax;
    const double f = d1 * d2 * e;
    sys->g.noalias() += f * xAJ;  // eq. 6.12
    Matrix6d h = -d2 * xAJ * xAJ.transpose() + J.transpose() * cell.inverse * J;
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            h(i, j) += 0.5 * (Ax(j) * q(i) + Ax(i) * q(j)) - (i == j ? Ax.dot(q) : 0.0);
    sys->H.noalias() += f * h;  // eq. 6.13
    return score;
}

// Minimises -score: a Newton step on the Hessian made positive definite (absolute
// eigenvalues, floored), limited to half a cell and 0.2 rad.
Vector6d newton_step(const LinearSystem& s, double resolution_m) {
    Eigen::SelfAdjointEigenSolver<Matrix6d> eig(-s.H);
    Vector6d lambda = eig.eigenvalues().cwiseAbs();
    const double floor_value = std::max(lambda.maxCoeff() * 1e-6, 1e-12);
    lambda = lambda.cwiseMax(floor_value);
    const Matrix6d V = eig.eigenvectors();
    Vector6d step = V * (V.transpose() * s.g).cwiseQuotient(lambda);  // -(-H)^-1 (-g)
    const double t = step.tail<3>().norm(), r = step.head<3>().norm();
    const double scale =
        std::min({1.0, 0.5 * resolution_m / std::max(t, 1e-12), 0.2 / std::max(r, 1e-12)});
    return step * scale;
}

}  // namespace

NdtLevel make_ndt_level(const PointCloud& reference_local,
                        double resolution_m,
                        double outlier_ratio,
                        int threads) {
    NdtLevel level;
    level.map = build_ndt_map(reference_local, resolution_m, 6, 0.01, threads);
    // Eq. 6.8: the Gaussian-plus-uniform mixture approximated by one Gaussian.
    const double c1 = 10.0 * (1.0 - outlier_ratio);
    const double c2 = outlier_ratio / std::pow(resolution_m, 3);
    const double d3 = -std::log(c2);
    level.d1 = -std::log(c1 + c2) - d3;
    level.d2 = -2.0 * std::log((-std::log(c1 * std::exp(-0.5) + c2) - d3) / level.d1);
    return level;
}

double ndt_score(const NdtLevel& level,
                 const std::vector<Eigen::Vector3f>& points,
                 const Eigen::Isometry3d& pose,
                 int threads,
                 LinearSystem* system) {
    const Eigen::Isometry3f Tf = pose.cast<float>();
    const LinearSystem total = chunked_sum<LinearSystem>(
        points.size(), threads, [&](std::size_t b, std::size_t e, LinearSystem& acc) {
            for (std::size_t i = b; i < e; ++i) {
                const Eigen::Vector3f qf = Tf * points[i];
                const VoxelKey key = level.map.key_of(qf);
                const Eigen::Vector3d q = qf.cast<double>();
                bool hit = false;
                for (const VoxelKey& o : direct7()) {
                    const NdtCell* cell = level.map.find(key + o);
                    if (!cell) continue;
                    const double s =
                        add_point(*cell, level.d1, level.d2, q, system ? &acc : nullptr);
                    acc.cost += s;
                    hit = hit || s > 0;
                }
                acc.count += hit ? 1 : 0;
            }
        });
    if (system) *system = total;
    return total.cost;
}

Estimate ndt_refine(const std::vector<NdtLevel>& ndt,
                    const std::vector<ScanLevel>& levels,
                    const Eigen::Isometry3d& initial,
                    const AlignConfig& cfg,
                    int threads,
                    const Constraint* remap) {
    Estimate est;
    est.pose = initial;
    for (std::size_t l = 0; l < levels.size(); ++l) {
        const NdtLevel& level = ndt[l];
        const auto& pts = levels[l].points;
        bool level_done = false;
        for (int it = 0; it < cfg.max_iterations && !level_done; ++it) {
            ++est.iterations;
            LinearSystem sys;
            const double score = ndt_score(level, pts, est.pose, threads, &sys);
            if (sys.count < 6) {
                est.message = "NDT: only " + std::to_string(sys.count) +
                              " scan points fall near a reference cell";
                return est;
            }
            Vector6d step = newton_step(sys, level.map.voxel_size_m());
            if (remap) step = remap_step(step, *remap, est.pose * remap->centre_in_scan);
            // Backtracking: accept the first fraction of the step that raises the score.
            bool improved = false;
            for (int k = 0; k < 8; ++k, step *= 0.5) {
                const Eigen::Isometry3d trial = exp_increment(step) * est.pose;
                if (ndt_score(level, pts, trial, threads) > score) {
                    est.pose = trial;
                    improved = true;
                    break;
                }
            }
            level_done = !improved || small_step(step, cfg.tolerance_m, cfg.tolerance_rad);
        }
        if (!level_done && l + 1 == levels.size()) {
            est.message = "NDT: no convergence in " + std::to_string(cfg.max_iterations) +
                          " iterations at the finest level";
            return est;
        }
    }
    est.converged = true;
    return est;
}

}  // namespace mapdiff::align
