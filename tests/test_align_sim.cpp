// Alignment on a simulated scene with exact poses (the office scenario): ICP and NDT from known
// offsets up to 0.5 m and 10 deg, the particle filter from 1.5 m and 30 deg, each within 5 cm
// and 1 deg of the true pose (bench/bench_align_convergence.cpp runs the 100-trial version); the
// prepared reference against the one-shot call, and the sequence aligner (chaining, fallback).

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/sequence_aligner.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

const sim::Simulation& office() {
    static const sim::Simulation s = [] {
        RunContext ctx;
        auto r = sim::simulate_scenario("office", 1, {}, ctx);
        EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
        return r.ok() ? std::move(*r) : sim::Simulation{};
    }();
    return s;
}

// A pose offset: rotation of `deg` about `axis`, then translation `t`.
Eigen::Isometry3d offset(const Eigen::Vector3d& t, double deg, const Eigen::Vector3d& axis) {
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    d.linear() = Eigen::AngleAxisd(deg * kDeg, axis.normalized()).toRotationMatrix();
    d.translation() = t;
    return d;
}

void expect_close(const align::AlignResult& r, const Eigen::Isometry3d& truth, const char* what) {
    const Eigen::Isometry3d d = r.pose.inverse() * truth;
    const double t_m = d.translation().norm();
    const double r_deg = Eigen::AngleAxisd(d.linear()).angle() / kDeg;
    std::printf("%s: %.4f m %.3f deg, %s, %.0f ms\n", what, t_m, r_deg, r.message.c_str(),
                r.time_ms);
    EXPECT_TRUE(r.converged) << what << ": " << r.message;
    EXPECT_LT(t_m, 0.05) << what;
    EXPECT_LT(r_deg, 1.0) << what;
}

}  // namespace

TEST(AlignSim, IcpAndNdtFromKnownOffsets) {
    const auto& s = office();
    ASSERT_FALSE(s.scans.empty());
    // In the sensor's frame (initial = truth * offset), up to the 0.5 m / 10 deg of issue 7.
    const Eigen::Isometry3d offsets[] = {
        offset({0.5, 0, 0}, 0, {0, 0, 1}),
        offset({0, -0.3, 0.1}, 10, {0, 0, 1}),
        offset({0.25, 0.25, -0.2}, 8, {1, 1, 1}),
        offset({-0.3, 0.2, 0}, 10, {1, 0, 0.3}),
    };
    RunContext ctx;
    int i = 0;
    for (const auto& d : offsets) {
        const auto& scan = s.scans[static_cast<std::size_t>(i) % s.scans.size()];
        for (auto m : {align::Method::Icp, align::Method::Ndt}) {
            auto r = align::align(s.reference, scan.cloud, scan.true_pose * d, m, {}, ctx);
            ASSERT_TRUE(r.ok()) << r.error().message;
            const std::string what =
                std::string(align::method_name(m)).append(" offset ").append(std::to_string(i));
            expect_close(*r, scan.true_pose, what.c_str());
        }
        ++i;
    }
}

TEST(AlignSim, ParticleFilterFromOneAndAHalfMetres) {
    const auto& s = office();
    ASSERT_FALSE(s.scans.empty());
    const auto& scan = s.scans.front();
    // About the sensor's position: x, y and yaw errors of a lost ground robot.
    Eigen::Isometry3d start = scan.true_pose;
    start.linear() = Eigen::AngleAxisd(30 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
                     scan.true_pose.linear();
    start.translation() += Eigen::Vector3d(1.2, -0.9, 0.0);
    RunContext ctx;
    auto r = align::align(s.reference, scan.cloud, start, align::Method::ParticleFilter, {}, ctx);
    ASSERT_TRUE(r.ok()) << r.error().message;
    expect_close(*r, scan.true_pose, "pf 1.5 m 30 deg");
}

// The reference prepared once gives the one-shot call's result bit for bit, for every method,
// and the same PreparedReference serves several scans.
TEST(AlignSim, PreparedReferenceMatchesOneShot) {
    const auto& s = office();
    ASSERT_GE(s.scans.size(), 2u);
    RunContext ctx;
    for (auto m : {align::Method::Icp, align::Method::Ndt, align::Method::ParticleFilter}) {
        auto prepared = align::prepare_reference(s.reference, m, {}, ctx);
        ASSERT_TRUE(prepared.ok()) << prepared.error().message;
        for (std::size_t i = 0; i < 2; ++i) {
            const auto& scan = s.scans[i];
            const Eigen::Isometry3d start = scan.true_pose * offset({0.2, -0.1, 0}, 5, {0, 0, 1});
            auto once = align::align(s.reference, scan.cloud, start, m, {}, ctx);
            auto reused = align::align(*prepared, scan.cloud, start, ctx);
            ASSERT_TRUE(once.ok() && reused.ok());
            const std::string what =
                std::string(align::method_name(m)) + " scan " + std::to_string(i);
            EXPECT_TRUE(once->pose.matrix() == reused->pose.matrix()) << what;
            EXPECT_EQ(once->converged, reused->converged) << what;
            EXPECT_EQ(once->iterations, reused->iterations) << what;
            EXPECT_EQ(once->fitness, reused->fitness) << what;
            expect_close(*reused, scan.true_pose, what.c_str());
        }
    }
}

// A constant localisation offset: with chaining, the correction learned on the first scan starts
// the next ones at their true poses; without, they start at the given ones.
TEST(AlignSim, ChainingLearnsAConstantOffset) {
    const auto& s = office();
    ASSERT_GE(s.scans.size(), 3u);
    RunContext ctx;
    auto prepared = align::prepare_reference(s.reference, align::Method::Icp, {}, ctx);
    ASSERT_TRUE(prepared.ok());
    // A localiser's error: its position 0.36 m off, its heading 4 deg (about the sensor).
    const Eigen::Matrix3d heading =
        Eigen::AngleAxisd(4 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    for (bool chain : {false, true}) {
        align::SequenceAligner aligner(*prepared, {.allow_degenerate = false, .chain = chain});
        for (std::size_t i = 0; i < s.scans.size(); ++i) {
            const auto& scan = s.scans[i];
            Eigen::Isometry3d given = scan.true_pose;
            given.linear() = heading * scan.true_pose.linear();
            given.translation() += Eigen::Vector3d(0.3, -0.2, 0);
            auto a = aligner.next(scan.cloud, given, ctx);
            ASSERT_TRUE(a.ok());
            ASSERT_TRUE(a->used) << a->result.message;
            expect_close(a->result, scan.true_pose, chain ? "chained" : "from given");
            const double start_error_m =
                (a->start.translation() - scan.true_pose.translation()).norm();
            if (chain && i > 0)
                EXPECT_LT(start_error_m, 0.03) << "scan " << i;
            else
                EXPECT_GT(start_error_m, 0.3) << "scan " << i;
        }
        EXPECT_EQ(aligner.counts().converged, static_cast<int>(s.scans.size()));
    }
}

// A pose far from the map cannot converge: the scan falls back to its given pose, counted.
TEST(AlignSim, UnconvergedScanFallsBackToItsGivenPose) {
    const auto& s = office();
    ASSERT_FALSE(s.scans.empty());
    RunContext ctx;
    auto prepared = align::prepare_reference(s.reference, align::Method::Ndt, {}, ctx);
    ASSERT_TRUE(prepared.ok());
    align::SequenceAligner aligner(*prepared, {});
    const Eigen::Isometry3d far = offset({40, 0, 0}, 0, {0, 0, 1}) * s.scans[0].true_pose;
    auto a = aligner.next(s.scans[0].cloud, far, ctx);
    ASSERT_TRUE(a.ok());
    EXPECT_FALSE(a->used);
    EXPECT_FALSE(a->fallback.empty());
    EXPECT_TRUE(a->pose.matrix() == far.matrix());
    EXPECT_EQ(aligner.counts().fell_back, 1);
}
