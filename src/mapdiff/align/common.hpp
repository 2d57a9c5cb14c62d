#pragma once
// Internal helpers of the align layer: 6-DoF increments, the deterministic parallel reduction
// and the result of one refinement stage. Increments are left perturbations
// delta = (omega, v): T <- [R(omega), v] * T, so a point q moves to R(omega) q + v.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <string>
#include <vector>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff::align {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

struct LinearSystem {
    Matrix6d H = Matrix6d::Zero();
    Vector6d g = Vector6d::Zero();
    double cost = 0.0;
    std::size_t count = 0;
    LinearSystem& operator+=(const LinearSystem& o) {
        H += o.H;
        g += o.g;
        cost += o.cost;
        count += o.count;
        return *this;
    }
};

// body(begin, end, acc) over fixed chunks of [0, n); chunk sums are added in chunk order, so
// the total is the same for any thread count.
template <class Acc, class Body>
Acc chunked_sum(std::size_t n, int threads, Body&& body, std::size_t chunk = 512) {
    const std::size_t chunks = (n + chunk - 1) / chunk;
    std::vector<Acc> parts(chunks);
    parallel_for_chunks(
        chunks, threads,
        [&](std::size_t b, std::size_t e) {
            for (std::size_t c = b; c < e; ++c)
                body(c * chunk, std::min(n, (c + 1) * chunk), parts[c]);
        },
        1);
    Acc total{};
    for (const auto& p : parts) total += p;
    return total;
}

inline Eigen::Isometry3d exp_increment(const Vector6d& delta) {
    const Eigen::Vector3d w = delta.head<3>();
    const double angle = w.norm();
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    if (angle > 0) d.linear() = Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
    d.translation() = delta.tail<3>();
    return d;
}

inline bool small_step(const Vector6d& delta, double tol_m, double tol_rad) {
    return delta.head<3>().norm() < tol_rad && delta.tail<3>().norm() < tol_m;
}

inline std::vector<Eigen::Vector3f> transform_points(const std::vector<Eigen::Vector3f>& pts,
                                                     const Eigen::Isometry3d& T,
                                                     int threads) {
    std::vector<Eigen::Vector3f> out(pts.size());
    const Eigen::Isometry3f Tf = T.cast<float>();
    parallel_for_chunks(pts.size(), threads, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) out[i] = Tf * pts[i];
    });
    return out;
}

// What one refinement stage returns (poses in the reference's origin-relative frame).
struct Estimate {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    int iterations = 0;
    bool converged = false;
    std::string message;
};

}  // namespace mapdiff::align
