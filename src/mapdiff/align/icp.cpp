#include "mapdiff/align/icp.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "mapdiff/align/degeneracy.hpp"

namespace mapdiff::align {

namespace {

constexpr double kPlaneEps = 1e-3;

Eigen::Matrix3f plane_covariance(const std::vector<Eigen::Vector3f>& pts,
                                 const std::vector<Neighbor>& nn) {
    if (nn.size() < 3) return Eigen::Matrix3f::Zero();
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& n : nn) mean += pts[static_cast<std::size_t>(n.index)].cast<double>();
    mean /= static_cast<double>(nn.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& n : nn) {
        const Eigen::Vector3d d = pts[static_cast<std::size_t>(n.index)].cast<double>() - mean;
        cov.noalias() += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    const Eigen::Vector3d values(kPlaneEps, 1.0, 1.0);
    return (eig.eigenvectors() * values.asDiagonal() * eig.eigenvectors().transpose())
        .cast<float>();
}

// Geman-McClure weight of residual r at scale c: rho(r) = (r^2 / 2) / (1 + r^2 / c^2).
double geman_mcclure_weight(double r, double c) {
    const double t = 1.0 + (r * r) / (c * c);
    return 1.0 / (t * t);
}

struct IterationOutcome {
    LinearSystem system;
    double median_distance_m = 0.0;
};

IterationOutcome linearise(const IcpTarget& target,
                           const ScanLevel& level,
                           const std::vector<Eigen::Vector3f>& moved,
                           const Eigen::Matrix3d& R,
                           double gate,
                           double kernel_scale,
                           int threads) {
    std::vector<Neighbor> nn(moved.size());
    target.tree.nearest_all(moved, static_cast<float>(gate), nn, threads);
    const double c = kernel_scale > 0 ? kernel_scale : gate / 3.0;
    IterationOutcome out;
    out.system = chunked_sum<LinearSystem>(
        moved.size(), threads, [&](std::size_t b, std::size_t e, LinearSystem& acc) {
            for (std::size_t i = b; i < e; ++i) {
                if (nn[i].index < 0) continue;
                const auto k = static_cast<std::size_t>(nn[i].index);
                const Eigen::Matrix3d Cq = target.covariances[k].cast<double>();
                if (Cq.isZero()) continue;
                const Eigen::Matrix3d Cp = level.covariances[i].cast<double>();
                // GICP's combined covariance (Segal et al. eq. 2); eps keeps it invertible.
                const Eigen::Matrix3d C =
                    Cq + R * Cp * R.transpose() + 1e-6 * Eigen::Matrix3d::Identity();
                const Eigen::Matrix3d M = C.inverse();
                const Eigen::Vector3d x = moved[i].cast<double>();
                const Eigen::Vector3d d = x - target.points[k].cast<double>();
                // Mahalanobis distance in metres: ~ the point-to-plane distance.
                const double m2 = d.dot(M * d) * kPlaneEps * (Cp.isZero() ? 1.0 : 2.0);
                if (level.residual_gate_m > 0 && m2 > level.residual_gate_m * level.residual_gate_m)
                    continue;
                const double w = geman_mcclure_weight(std::sqrt(m2), c);
                Eigen::Matrix<double, 3, 6> J;  // d (x - q) / d (omega, v)
                J.leftCols<3>() << 0, x.z(), -x.y(), -x.z(), 0, x.x(), x.y(), -x.x(), 0;
                J.rightCols<3>().setIdentity();
                const Eigen::Matrix<double, 6, 3> JtM = J.transpose() * M;
                acc.H.noalias() += w * JtM * J;
                acc.g.noalias() += w * JtM * d;
                acc.cost += w * m2;
                ++acc.count;
            }
        });
    std::vector<float> d;
    d.reserve(nn.size());
    for (const auto& n : nn)
        if (n.index >= 0) d.push_back(std::sqrt(n.distance_sq));
    if (!d.empty()) {
        auto mid = d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2);
        std::nth_element(d.begin(), mid, d.end());
        out.median_distance_m = *mid;
    }
    return out;
}

}  // namespace

std::vector<Eigen::Matrix3f> plane_covariances(const std::vector<Eigen::Vector3f>& queries,
                                               const std::vector<Eigen::Vector3f>& cloud,
                                               const KdTree& tree,
                                               int neighbours,
                                               int threads) {
    std::vector<Eigen::Matrix3f> out(queries.size());
    parallel_for_chunks(
        queries.size(), threads,
        [&](std::size_t b, std::size_t e) {
            std::vector<Neighbor> nn;
            for (std::size_t i = b; i < e; ++i) {
                tree.knn(queries[i], static_cast<std::size_t>(neighbours), nn);
                out[i] = plane_covariance(cloud, nn);
            }
        },
        256);
    return out;
}

std::vector<Eigen::Vector3f> plane_normals(const std::vector<Eigen::Matrix3f>& covariances,
                                           int threads) {
    std::vector<Eigen::Vector3f> out(covariances.size(), Eigen::Vector3f::Zero());
    parallel_for_chunks(covariances.size(), threads, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) {
            if (covariances[i].isZero()) continue;
            // The regularised covariance keeps the neighbourhood's eigenvectors; its eps
            // eigenvalue belongs to the normal.
            Eigen::SelfAdjointEigenSolver<Eigen::Matrix3f> eig(covariances[i]);
            out[i] = eig.eigenvectors().col(0);
        }
    });
    return out;
}

IcpTarget make_icp_target(std::vector<Eigen::Vector3f> points,
                          const std::vector<Eigen::Vector3f>* neighbourhood,
                          int neighbours,
                          int threads) {
    KdTree tree(points, 16, threads);
    auto covariances = [&] {
        if (!neighbourhood) return plane_covariances(points, points, tree, neighbours, threads);
        const KdTree fine(*neighbourhood, 16, threads);
        return plane_covariances(points, *neighbourhood, fine, neighbours, threads);
    }();
    auto normals = plane_normals(covariances, threads);
    return IcpTarget{std::move(points), std::move(covariances), std::move(normals),
                     std::move(tree)};
}

void add_covariances(std::span<ScanLevel> levels,
                     const std::vector<Eigen::Vector3f>& neighbourhood,
                     int neighbours,
                     int threads) {
    const KdTree tree(neighbourhood, 16, threads);
    for (auto& level : levels) {
        level.covariances =
            plane_covariances(level.points, neighbourhood, tree, neighbours, threads);
    }
}

Estimate icp_refine(const IcpTarget& target,
                    const std::vector<ScanLevel>& levels,
                    const Eigen::Isometry3d& initial,
                    const AlignConfig& cfg,
                    int threads,
                    const Constraint* remap) {
    Estimate est;
    est.pose = initial;
    const int nlevels = static_cast<int>(levels.size());
    for (int l = 0; l < nlevels; ++l) {
        const ScanLevel& level = levels[static_cast<std::size_t>(l)];
        const bool fixed = level.gate_m > 0;
        const double min_gate = fixed                          ? level.gate_m
                                : cfg.min_correspondence_m > 0 ? cfg.min_correspondence_m
                                                               : 2.0 * level.voxel_m;
        double gate =
            fixed ? level.gate_m : std::max(min_gate, cfg.max_correspondence_m / std::pow(2.0, l));
        const double kernel = fixed ? level.kernel_m : cfg.kernel_scale_m;
        bool level_done = false;
        for (int it = 0; it < cfg.max_iterations && !level_done; ++it) {
            ++est.iterations;
            const auto moved = transform_points(level.points, est.pose, threads);
            const IterationOutcome o =
                linearise(target, level, moved, est.pose.linear(), gate, kernel, threads);
            if (o.system.count < 6) {
                est.converged = false;
                est.message = "ICP: only " + std::to_string(o.system.count) +
                              " correspondences within " + std::to_string(gate) + " m";
                return est;
            }
            Vector6d delta = o.system.H.ldlt().solve(-o.system.g);
            if (remap) delta = remap_step(delta, *remap, est.pose * remap->centre_in_scan);
            if (!delta.allFinite()) {
                est.message = "ICP: degenerate geometry (singular normal equations)";
                return est;
            }
            est.pose = exp_increment(delta) * est.pose;
            gate = std::clamp(3.0 * 1.4826 * o.median_distance_m, min_gate, gate);
            level_done = small_step(delta, cfg.tolerance_m, cfg.tolerance_rad);
        }
        if (!level_done && l == nlevels - 1) {
            est.converged = false;
            est.message = "ICP: no convergence in " + std::to_string(cfg.max_iterations) +
                          " iterations at the finest level";
            return est;
        }
    }
    est.converged = true;
    return est;
}

}  // namespace mapdiff::align
