// Alignment against oracles: fast_gicp's relative.txt for the velodyne pair, ICP and NDT agreeing
// on PCL's room pair, known random perturbations, an added object, and a pair that cannot align.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <numbers>
#include <random>

#include "mapdiff/align/align.hpp"
#include "mapdiff/core/kdtree.hpp"
#include "mapdiff/core/ndt_cell.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/pose_io.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
const fs::path kData = MAPDIFF_REAL_DATA;

struct PoseError {
    double translation_m = 0, rotation_deg = 0;
};

PoseError pose_error(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    const Eigen::Isometry3d d = a.inverse() * b;
    return {d.translation().norm(), Eigen::AngleAxisd(d.linear()).angle() / kDeg};
}

// A random pose of translation `t_m` and rotation `r_deg` (uniform magnitudes up to the bounds,
// uniform directions), applied in the scan's frame: initial = truth * perturbation.
Eigen::Isometry3d perturbation(std::mt19937_64& rng, double t_m, double r_deg) {
    std::normal_distribution<double> n(0, 1);
    std::uniform_real_distribution<double> u(0, 1);
    Eigen::Vector3d axis(n(rng), n(rng), n(rng)), dir(n(rng), n(rng), n(rng));
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    d.linear() = Eigen::AngleAxisd(u(rng) * r_deg * kDeg, axis.normalized()).toRotationMatrix();
    d.translation() = dir.normalized() * u(rng) * t_m;
    return d;
}

struct Pair {
    PointCloud reference, scan;
    bool ok = false;
};

Pair load_pair(const fs::path& ref, const fs::path& scan) {
    Pair p;
    auto r = io::read_cloud(ref);
    auto s = io::read_cloud(scan);
    if (!r || !s) return p;
    p.reference = std::move(*r);
    p.scan = std::move(*s);
    p.ok = true;
    return p;
}

Pair velodyne() {
    return load_pair(kData / "fast_gicp-velodyne/251370668.pcd",
                     kData / "fast_gicp-velodyne/251371071.pcd");
}
Pair room() {
    return load_pair(kData / "pcl-room/room_scan1.pcd", kData / "pcl-room/room_scan2.pcd");
}

Eigen::Isometry3d velodyne_truth() {
    return *io::parse_pose((kData / "fast_gicp-velodyne/relative.txt").string());
}

// PCL's NDT tutorial initial guess for room_scan2 -> room_scan1.
Eigen::Isometry3d room_guess() {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(0.6931, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(1.79387, 0.720047, 0);
    return T;
}

align::AlignResult run(const Pair& p,
                       const Eigen::Isometry3d& initial,
                       align::Method m,
                       const align::AlignConfig& cfg = {}) {
    RunContext ctx;
    auto r = align::align(p.reference, p.scan, initial, m, cfg, ctx);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? *r : align::AlignResult{};
}

}  // namespace

TEST(NdtCell, StatisticsMatchBruteForce) {
    std::mt19937_64 rng(3);
    std::normal_distribution<float> n(0, 1);
    PointCloud cloud;
    for (int i = 0; i < 5000; ++i)
        cloud.points.push_back({4.0f * n(rng), 4.0f * n(rng), 0.05f * n(rng)});
    const double v = 1.0;
    const auto map = build_ndt_map(cloud, v, 6, 0.01, 2);
    ASSERT_GT(map.size(), 10u);
    std::size_t checked = 0;
    for (std::size_t c = 0; c < map.size(); ++c) {
        const VoxelKey key = map.keys()[c];
        std::vector<Eigen::Vector3d> in;
        for (const auto& p : cloud.points)
            if (voxel_key(p, 1.0f) == key) in.push_back(p.cast<double>());
        ASSERT_GE(in.size(), 6u);
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        for (const auto& p : in) mean += p;
        mean /= static_cast<double>(in.size());
        Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
        for (const auto& p : in) cov += (p - mean) * (p - mean).transpose();
        cov /= static_cast<double>(in.size() - 1);
        const NdtCell& cell = map.cells()[c];
        EXPECT_EQ(cell.count, in.size());
        EXPECT_LT((cell.mean - mean).norm(), 1e-9);
        EXPECT_LT((cell.covariance - cov).norm(), 1e-9);
        // Regularised inverse: eigenvalues clamped to 1 % of the largest.
        const Eigen::Matrix3d back =
            cell.eigenvectors * cell.eigenvalues.asDiagonal() * cell.eigenvectors.transpose();
        EXPECT_LT((back - cov).norm(), 1e-9);
        const Eigen::Vector3d clamped = cell.eigenvalues.cwiseMax(0.01 * cell.eigenvalues(2));
        const Eigen::Matrix3d reg =
            cell.eigenvectors * clamped.asDiagonal() * cell.eigenvectors.transpose();
        EXPECT_LT((cell.inverse * reg - Eigen::Matrix3d::Identity()).norm(), 1e-6);
        ++checked;
    }
    // Voxels under min_points are left out; every kept voxel was checked above.
    std::size_t kept_points = 0;
    for (const auto& c : map.cells()) kept_points += c.count;
    EXPECT_LE(kept_points, cloud.size());
    EXPECT_EQ(checked, map.size());
    const auto map1 = build_ndt_map(cloud, v, 6, 0.01, 1);
    ASSERT_EQ(map1.size(), map.size());
    for (std::size_t c = 0; c < map.size(); ++c)
        EXPECT_EQ(map1.cells()[c].covariance, map.cells()[c].covariance);
}

// relative.txt is fast_gicp's GICP on every point. Voxel centroids move the optimum by about
// 0.1 degree from it; the fine level (a sample of the scan's own points, covariances from full
// resolution) reaches issue 7's 2 cm / 0.1 deg, as does the precise setting (1 cm voxels, wide
// gate and weak kernel).
TEST(Align, VelodyneMatchesRelativeTxt) {
    const Pair p = velodyne();
    if (!p.ok) GTEST_SKIP() << "fast_gicp-velodyne not found under " << kData;
    align::AlignConfig precise;
    precise.voxel_size_m = 0.01;
    precise.levels = 4;
    precise.min_correspondence_m = 1.0;
    precise.kernel_scale_m = 1.0;
    align::AlignConfig fine;
    fine.fine_points = 10000;
    const auto icp = run(p, Eigen::Isometry3d::Identity(), align::Method::Icp, precise);
    const auto ndt = run(p, Eigen::Isometry3d::Identity(), align::Method::Ndt);
    const auto fast = run(p, Eigen::Isometry3d::Identity(), align::Method::Icp);
    const auto full = run(p, Eigen::Isometry3d::Identity(), align::Method::Icp, fine);
    for (const auto* r : {&icp, &ndt, &fast, &full}) {
        const PoseError e = pose_error(r->pose, velodyne_truth());
        std::printf("velodyne: %.4f m %.4f deg fitness %.3f rmse %.4f it %d %.1f ms %s\n",
                    e.translation_m, e.rotation_deg, r->fitness, r->rmse_m, r->iterations,
                    r->time_ms, r->message.c_str());
        EXPECT_TRUE(r->converged) << r->message;
    }
    // Measured: fine level 0.77 cm / 0.08-0.09 deg (here / through the CLI), precise 0.57 cm /
    // 0.055 deg.
    for (const auto* r : {&icp, &full}) {
        const PoseError e = pose_error(r->pose, velodyne_truth());
        EXPECT_LT(e.translation_m, 0.02);
        EXPECT_LT(e.rotation_deg, 0.1);
    }
    // Defaults (0.1 m voxels) and NDT (0.5 m cells): measured 1.95 cm / 0.12 deg and
    // 2.6 cm / 0.12 deg; checked against the looser 3 cm / 0.2 deg.
    for (const auto* r : {&ndt, &fast}) {
        const PoseError f = pose_error(r->pose, velodyne_truth());
        EXPECT_LT(f.translation_m, 0.03);
        EXPECT_LT(f.rotation_deg, 0.2);
    }
}

TEST(Align, RoomFromPclGuessIcpAndNdtAgree) {
    const Pair p = room();
    if (!p.ok) GTEST_SKIP() << "pcl-room not found under " << kData;
    const auto icp = run(p, room_guess(), align::Method::Icp);
    const auto ndt = run(p, room_guess(), align::Method::Ndt);
    const PoseError e = pose_error(icp.pose, ndt.pose);
    std::printf(
        "room icp vs ndt: %.4f m %.4f deg; icp fit %.3f rmse %.4f %.1f ms; ndt fit %.3f "
        "rmse %.4f %.1f ms\n",
        e.translation_m, e.rotation_deg, icp.fitness, icp.rmse_m, icp.time_ms, ndt.fitness,
        ndt.rmse_m, ndt.time_ms);
    EXPECT_TRUE(icp.converged) << icp.message;
    EXPECT_TRUE(ndt.converged) << ndt.message;
    EXPECT_LT(e.translation_m, 0.02);
    EXPECT_LT(e.rotation_deg, 0.2);
}

namespace {

struct Rate {
    int success = 0, flagged = 0, silent_wrong = 0, trials = 0;
};

// Trials from truth * perturbation; success: converged and within 5 cm / 0.5 deg of the truth.
// A wrong pose reported as converged is counted separately (it must not happen).
Rate trials(const Pair& p,
            const Eigen::Isometry3d& truth,
            align::Method m,
            int n,
            double t_m,
            double r_deg,
            const align::AlignConfig& cfg,
            std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    Rate rate;
    for (int i = 0; i < n; ++i) {
        const Eigen::Isometry3d initial = truth * perturbation(rng, t_m, r_deg);
        const auto r = run(p, initial, m, cfg);
        const PoseError e = pose_error(r.pose, truth);
        const bool close = e.translation_m < 0.05 && e.rotation_deg < 0.5;
        ++rate.trials;
        if (r.converged && close) ++rate.success;
        if (!r.converged) ++rate.flagged;
        if (r.converged && !close) ++rate.silent_wrong;
    }
    std::printf("%s %.2f m %.0f deg: %d / %d converged close, %d flagged, %d wrong unflagged\n",
                std::string(align::method_name(m)).c_str(), t_m, r_deg, rate.success, rate.trials,
                rate.flagged, rate.silent_wrong);
    return rate;
}

}  // namespace

TEST(Align, ConvergesFromHalfMetreTenDegrees) {
    const Pair p = velodyne();
    if (!p.ok) GTEST_SKIP() << "fast_gicp-velodyne not found under " << kData;
    for (auto m : {align::Method::Icp, align::Method::Ndt}) {
        const Rate r = trials(p, velodyne_truth(), m, 12, 0.5, 10.0, {}, 42);
        EXPECT_GE(r.success, 11);  // 95 % of 12, rounded down
        EXPECT_EQ(r.silent_wrong, 0);
    }
}

TEST(Align, ParticleFilterFromTwoMetresFortyFiveDegrees) {
    const Pair p = velodyne();
    if (!p.ok) GTEST_SKIP() << "fast_gicp-velodyne not found under " << kData;
    // x, y and yaw errors up to the bounds (a ground robot's unknowns), z and tilt small.
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1, 1);
    int success = 0, wrong = 0;
    const int n = 6;
    for (int i = 0; i < n; ++i) {
        Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
        const double a = u(rng) * std::numbers::pi, len = 2.0 * std::abs(u(rng));
        d.translation() = Eigen::Vector3d(len * std::cos(a), len * std::sin(a), 0.05 * u(rng));
        d.linear() = (Eigen::AngleAxisd(45.0 * kDeg * u(rng), Eigen::Vector3d::UnitZ()) *
                      Eigen::AngleAxisd(1.0 * kDeg * u(rng), Eigen::Vector3d::UnitX()))
                         .toRotationMatrix();
        const Eigen::Isometry3d initial = d * velodyne_truth();
        const auto r = run(p, initial, align::Method::ParticleFilter);
        const PoseError e = pose_error(r.pose, velodyne_truth());
        const bool close = e.translation_m < 0.05 && e.rotation_deg < 0.5;
        std::printf("pf trial %d: start %.2f m %.1f deg -> %.4f m %.3f deg, %s, %.0f ms\n", i,
                    d.translation().norm(), Eigen::AngleAxisd(d.linear()).angle() / kDeg,
                    e.translation_m, e.rotation_deg, r.message.c_str(), r.time_ms);
        success += r.converged && close;
        wrong += r.converged && !close;
    }
    EXPECT_GE(success, n - 0);
    EXPECT_EQ(wrong, 0);
}

// A 4 x 4 x 2 m block of new points (a parked van) next to the sensor must not pull the pose.
TEST(Align, AddedObjectDoesNotPullThePose) {
    Pair p = velodyne();
    if (!p.ok) GTEST_SKIP() << "fast_gicp-velodyne not found under " << kData;
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<float> u(0, 1);
    const std::size_t before = p.scan.size();
    for (int i = 0; i < 15000; ++i) {  // the faces of a box 3..7 m ahead
        const float a = u(rng), b = u(rng);
        const int face = i % 3;
        Eigen::Vector3f q = face == 0   ? Eigen::Vector3f(3.0f, -2.0f + 4 * a, -1.5f + 2 * b)
                            : face == 1 ? Eigen::Vector3f(3.0f + 4 * a, -2.0f, -1.5f + 2 * b)
                                        : Eigen::Vector3f(3.0f + 4 * a, -2.0f + 4 * b, 0.5f);
        p.scan.points.push_back(q);
    }
    p.scan.resize(p.scan.size());
    std::printf("added %zu object points to %zu\n", p.scan.size() - before, before);
    align::AlignConfig fine;  // the fine level's wide gate must not pull it either
    fine.fine_points = 10000;
    for (auto [m, cfg] : {std::pair{align::Method::Icp, align::AlignConfig{}},
                          std::pair{align::Method::Ndt, align::AlignConfig{}},
                          std::pair{align::Method::Icp, fine}}) {
        const auto r = run(p, Eigen::Isometry3d::Identity(), m, cfg);
        const PoseError e = pose_error(r.pose, velodyne_truth());
        std::printf("with object %s (fine_points %d): %.4f m %.4f deg fitness %.3f\n",
                    std::string(align::method_name(m)).c_str(), cfg.fine_points, e.translation_m,
                    e.rotation_deg, r.fitness);
        EXPECT_TRUE(r.converged) << r.message;
        EXPECT_LT(e.translation_m, 0.03);
        EXPECT_LT(e.rotation_deg, 0.2);
    }
}

TEST(Align, NonOverlappingPairIsFlagged) {
    const Pair p = velodyne();
    if (!p.ok) GTEST_SKIP() << "fast_gicp-velodyne not found under " << kData;
    Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
    far.translation() = Eigen::Vector3d(500, 0, 0);
    for (auto m : {align::Method::Icp, align::Method::Ndt, align::Method::ParticleFilter}) {
        const auto r = run(p, far, m);
        std::printf("non-overlapping %s: converged %d, %s\n",
                    std::string(align::method_name(m)).c_str(), r.converged, r.message.c_str());
        EXPECT_FALSE(r.converged);
        EXPECT_FALSE(r.message.empty());
    }
}

TEST(Align, BadInputIsAnError) {
    PointCloud empty, one;
    one.points.push_back({0, 0, 0});
    RunContext ctx;
    EXPECT_FALSE(
        align::align(empty, one, Eigen::Isometry3d::Identity(), align::Method::Icp, {}, ctx).ok());
    align::AlignConfig bad;
    bad.voxel_size_m = -1;
    EXPECT_FALSE(
        align::align(one, one, Eigen::Isometry3d::Identity(), align::Method::Icp, bad, ctx).ok());
    EXPECT_FALSE(align::parse_method("sgd").ok());
}
