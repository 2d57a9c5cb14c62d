#include "mapdiff/align/degeneracy.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <limits>

namespace mapdiff::align {

namespace {

struct InformationSum {
    Matrix6d H = Matrix6d::Zero();
    std::size_t count = 0;
    InformationSum& operator+=(const InformationSum& o) {
        H += o.H;
        count += o.count;
        return *this;
    }
};

struct Moments {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double sum_sq = 0.0;
    std::size_t count = 0;
    Moments& operator+=(const Moments& o) {
        sum += o.sum;
        sum_sq += o.sum_sq;
        count += o.count;
        return *this;
    }
};

std::string vector_text(const Eigen::Vector3d& v) {
    // Rounded first, so that a component a hair below zero reads 0.00, not -0.00.
    const Eigen::Vector3d r = (v * 100.0).array().round() / 100.0 + 0.0;
    char buf[64];
    std::snprintf(buf, sizeof buf, "(%.2f, %.2f, %.2f)", r.x(), r.y(), r.z());
    return buf;
}

}  // namespace

Constraint constraint_from_information(const Matrix6d& information,
                                       std::size_t inliers,
                                       const Eigen::Vector3d& centre,
                                       double scale_m,
                                       double min_information) {
    Constraint c;
    c.inliers = inliers;
    c.centre = centre;
    c.scale_m = scale_m;
    if (inliers == 0) {
        c.weak_directions = 6;
        c.condition = std::numeric_limits<double>::infinity();
        c.weak = "no scan point near the reference";
        return c;
    }
    Eigen::SelfAdjointEigenSolver<Matrix6d> eig(information / static_cast<double>(inliers));
    c.information = eig.eigenvalues().cwiseMax(0.0);
    c.directions = eig.eigenvectors();
    const double smallest = c.information(0), largest = c.information(5);
    c.condition = smallest > 0 ? largest / smallest : std::numeric_limits<double>::infinity();
    for (int i = 0; i < 6; ++i) c.weak_directions += c.information(i) < min_information;
    c.weak = describe_weak_directions(c);
    return c;
}

Constraint analyse_constraint(const IcpTarget& target,
                              const std::vector<Eigen::Vector3f>& moved,
                              double gate,
                              double min_information,
                              int threads) {
    std::vector<Neighbor> nn(moved.size());
    target.tree.nearest_all(moved, static_cast<float>(gate), nn, threads);
    const auto usable = [&](std::size_t i) {
        return nn[i].index >= 0 && !target.normals[static_cast<std::size_t>(nn[i].index)].isZero();
    };
    // The centroid and RMS radius of the inliers: rotation about the centroid, scaled to metres.
    const Moments m = chunked_sum<Moments>(
        moved.size(), threads, [&](std::size_t b, std::size_t e, Moments& acc) {
            for (std::size_t i = b; i < e; ++i)
                if (usable(i)) {
                    const Eigen::Vector3d x = moved[i].cast<double>();
                    acc.sum += x;
                    acc.sum_sq += x.squaredNorm();
                    ++acc.count;
                }
        });
    if (m.count == 0) return constraint_from_information(Matrix6d::Zero(), 0, {}, 1.0, 0.0);
    const Eigen::Vector3d centre = m.sum / static_cast<double>(m.count);
    const double var = m.sum_sq / static_cast<double>(m.count) - centre.squaredNorm();
    const double scale = std::sqrt(std::max(var, 1e-12));
    const InformationSum info = chunked_sum<InformationSum>(
        moved.size(), threads, [&](std::size_t b, std::size_t e, InformationSum& acc) {
            for (std::size_t i = b; i < e; ++i) {
                if (!usable(i)) continue;
                const Eigen::Vector3d n =
                    target.normals[static_cast<std::size_t>(nn[i].index)].cast<double>();
                const Eigen::Vector3d r = moved[i].cast<double>() - centre;
                Vector6d a;
                a << r.cross(n) / scale, n;  // d(n . residual) / d(omega * L, v')
                acc.H.noalias() += a * a.transpose();
                ++acc.count;
            }
        });
    return constraint_from_information(info.H, info.count, centre, scale, min_information);
}

Vector6d remap_step(const Vector6d& delta, const Constraint& c, const Eigen::Vector3d& centre) {
    if (c.weak_directions == 0) return delta;
    // To the centred, scaled coordinates: omega_s = L omega, v' = v + omega x c.
    const Eigen::Vector3d w = delta.head<3>();
    Vector6d s;
    s << c.scale_m * w, delta.tail<3>() + w.cross(centre);
    // Keep the components along the well-constrained eigenvectors only (Zhang et al. eq. 8 for a
    // symmetric information matrix, whose eigenvectors are orthonormal).
    const auto strong = c.directions.rightCols(6 - c.weak_directions);
    const Vector6d p = strong * (strong.transpose() * s);
    const Eigen::Vector3d wp = p.head<3>() / c.scale_m;
    Vector6d out;
    out << wp, p.tail<3>() - wp.cross(centre);
    return out;
}

std::string describe_weak_directions(const Constraint& c) {
    std::string out;
    for (int i = 0; i < c.weak_directions; ++i) {
        const Vector6d d = c.directions.col(i);
        const Eigen::Vector3d rot = d.head<3>(), trans = d.tail<3>();
        const bool is_rotation = rot.norm() > trans.norm();
        Eigen::Vector3d axis = is_rotation ? rot.normalized() : trans.normalized();
        // Sign convention: the largest component positive.
        Eigen::Index k = 0;
        axis.cwiseAbs().maxCoeff(&k);
        if (axis(k) < 0) axis = -axis;
        if (!out.empty()) out.append("; ");
        out.append(is_rotation ? "rotation about " : "translation along ");
        out.append(vector_text(axis));
        char info[48];
        std::snprintf(info, sizeof info, " (information %.4f)", c.information(i));
        out.append(info);
    }
    return out;
}

}  // namespace mapdiff::align
