// Degeneracy of the alignment (Zhang, Kaess & Singh 2016) against geometry whose unconstrained
// directions are known in closed form: a flat floor leaves x, y and yaw free (3 directions), an
// endless corridor leaves the motion along it free (1), a closed box room none. align() must
// report those as degenerate (not converged), keep the free directions at the initial pose when
// remapping, and still correct the determined ones.

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <numbers>
#include <random>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/degeneracy.hpp"

using namespace mapdiff;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
using Vector6d = Eigen::Matrix<double, 6, 1>;

// Uniform samples of axis-aligned rectangles: each face is (fixed axis, value, lo, hi of the two
// other axes), with density per square metre and 1 mm of noise along the normal.
struct Face {
    int axis;
    float value;
    Eigen::Vector2f lo, hi;
};

PointCloud sample(const std::vector<Face>& faces, double per_m2, std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    std::normal_distribution<float> noise(0.0f, 0.001f);
    PointCloud c;
    for (const Face& f : faces) {
        const Eigen::Vector2f size = f.hi - f.lo;
        const auto n = static_cast<std::size_t>(per_m2 * size.x() * size.y());
        std::uniform_real_distribution<float> u(0.0f, 1.0f);
        for (std::size_t i = 0; i < n; ++i) {
            const Eigen::Vector2f uv = f.lo + Eigen::Vector2f(u(rng), u(rng)).cwiseProduct(size);
            Eigen::Vector3f p;
            p(f.axis) = f.value + noise(rng);
            p((f.axis + 1) % 3) = uv.x();
            p((f.axis + 2) % 3) = uv.y();
            c.points.push_back(p);
        }
    }
    return c;
}

std::vector<Face> floor_faces(float half) {
    return {{2, 0.0f, {-half, -half}, {half, half}}};
}

// Along x: floor, ceiling at 3 m, walls at y = +-1.5 m.
std::vector<Face> corridor_faces(float x0, float x1) {
    return {{2, 0.0f, {x0, -1.5f}, {x1, 1.5f}},
            {2, 3.0f, {x0, -1.5f}, {x1, 1.5f}},
            {1, -1.5f, {0.0f, x0}, {3.0f, x1}},
            {1, 1.5f, {0.0f, x0}, {3.0f, x1}}};
}

// A closed 8 x 6 x 3 m room.
std::vector<Face> box_faces() {
    return {{2, 0.0f, {-4, -3}, {4, 3}}, {2, 3.0f, {-4, -3}, {4, 3}}, {0, -4.0f, {-3, 0}, {3, 3}},
            {0, 4.0f, {-3, 0}, {3, 3}},  {1, -3.0f, {0, -4}, {3, 4}}, {1, 3.0f, {0, -4}, {3, 4}}};
}

// The squared length of a unit 6-vector's projection onto the result's weak directions.
double weak_share(const align::Constraint& c, const Vector6d& v) {
    double share = 0;
    for (int i = 0; i < c.weak_directions; ++i) {
        const double d = c.directions.col(i).dot(v.normalized());
        share += d * d;
    }
    return share;
}

Vector6d unit(int i) {
    Vector6d v = Vector6d::Zero();
    v(i) = 1.0;
    return v;
}
// Indices of the 6-vectors: rotation about x, y, z (0-2), translation along x, y, z (3-5).
enum { kRx, kRy, kRz, kTx, kTy, kTz };

Eigen::Isometry3d offset(const Eigen::Vector3d& t, double deg, const Eigen::Vector3d& axis) {
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    d.linear() = Eigen::AngleAxisd(deg * kDeg, axis.normalized()).toRotationMatrix();
    d.translation() = t;
    return d;
}

align::AlignResult run(const PointCloud& ref,
                       const PointCloud& scan,
                       const Eigen::Isometry3d& initial,
                       align::Method m,
                       const align::AlignConfig& cfg = {}) {
    RunContext ctx;
    auto r = align::align(ref, scan, initial, m, cfg, ctx);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? *r : align::AlignResult{};
}

}  // namespace

TEST(AlignDegeneracy, FloorLeavesXYAndYawFree) {
    const PointCloud ref = sample(floor_faces(6.0f), 200, 1);
    const PointCloud scan = sample(floor_faces(3.0f), 200, 2);  // truth: identity
    for (auto m : {align::Method::Icp, align::Method::Ndt}) {
        const auto r = run(ref, scan, Eigen::Isometry3d::Identity(), m);
        SCOPED_TRACE(std::string(align::method_name(m)));
        EXPECT_TRUE(r.degenerate);
        EXPECT_FALSE(r.converged);
        EXPECT_EQ(r.constraint.weak_directions, 3) << r.constraint.weak;
        for (int i : {kTx, kTy, kRz}) EXPECT_GT(weak_share(r.constraint, unit(i)), 0.99) << i;
        for (int i : {kTz, kRx, kRy}) EXPECT_LT(weak_share(r.constraint, unit(i)), 0.01) << i;
        EXPECT_NE(r.message.find("degenerate"), std::string::npos) << r.message;
    }
}

TEST(AlignDegeneracy, CorridorLeavesTheMotionAlongItFree) {
    const PointCloud ref = sample(corridor_faces(-12.0f, 12.0f), 100, 3);
    const PointCloud scan = sample(corridor_faces(-4.0f, 4.0f), 100, 4);
    for (auto m : {align::Method::Icp, align::Method::Ndt}) {
        const auto r = run(ref, scan, Eigen::Isometry3d::Identity(), m);
        SCOPED_TRACE(std::string(align::method_name(m)));
        EXPECT_TRUE(r.degenerate);
        EXPECT_FALSE(r.converged);
        ASSERT_EQ(r.constraint.weak_directions, 1) << r.constraint.weak;
        EXPECT_GT(weak_share(r.constraint, unit(kTx)), 0.99);
        EXPECT_NE(r.constraint.weak.find("translation along (1.00, 0.00, 0.00)"), std::string::npos)
            << r.constraint.weak;
    }
}

TEST(AlignDegeneracy, BoxRoomIsDetermined) {
    const PointCloud ref = sample(box_faces(), 60, 5);
    const PointCloud scan = sample(box_faces(), 60, 6);
    const Eigen::Isometry3d initial = offset({0.2, -0.15, 0.1}, 4, {1, 2, 3});
    for (auto m : {align::Method::Icp, align::Method::Ndt}) {
        const auto r = run(ref, scan, initial, m);
        SCOPED_TRACE(std::string(align::method_name(m)));
        EXPECT_FALSE(r.degenerate) << r.constraint.weak;
        EXPECT_TRUE(r.converged) << r.message;
        EXPECT_EQ(r.constraint.weak_directions, 0);
        // Six faces of a near-cube: every translation gets roughly a third of the normals.
        EXPECT_GT(r.constraint.information(0), 0.05);
        EXPECT_LT(r.pose.translation().norm(), 0.01);
        EXPECT_LT(Eigen::AngleAxisd(r.pose.linear()).angle(), 0.1 * kDeg);
    }
}

// Remapping: from an initial pose off in every direction, the determined directions are
// corrected and the free ones keep the initial guess instead of sliding.
TEST(AlignDegeneracy, RemappingCorrectsOnlyTheDeterminedDirections) {
    const PointCloud ref = sample(corridor_faces(-12.0f, 12.0f), 100, 7);
    const PointCloud scan = sample(corridor_faces(-4.0f, 4.0f), 100, 8);
    const Eigen::Isometry3d initial = offset({0.4, 0.2, -0.1}, 5, {0.2, 0.3, 1.0});
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& p : scan.points) centroid += p.cast<double>() / double(scan.size());
    for (auto m : {align::Method::Icp, align::Method::Ndt}) {
        const auto r = run(ref, scan, initial, m);
        SCOPED_TRACE(std::string(align::method_name(m)));
        EXPECT_TRUE(r.degenerate);
        EXPECT_TRUE(r.remapped);
        const Eigen::Vector3d t = r.pose.translation();
        // y, z and the rotation are determined by the walls, floor and ceiling.
        EXPECT_LT(std::abs(t.y()), 0.01) << t.transpose();
        EXPECT_LT(std::abs(t.z()), 0.01) << t.transpose();
        EXPECT_LT(Eigen::AngleAxisd(r.pose.linear()).angle(), 0.1 * kDeg);
        // x is not: the scan's centroid stays where the initial pose put it (the rotation is
        // corrected about the centroid, which moves the scan's origin along x, not the centroid).
        const Eigen::Vector3d c = r.pose * centroid;
        const Eigen::Vector3d c0 = initial * centroid;
        EXPECT_NEAR(c.x(), c0.x(), 0.01);
    }
    // Without remapping the pose is still flagged, whatever it slid to.
    align::AlignConfig cfg;
    cfg.remap_degenerate = false;
    const auto r = run(ref, scan, initial, align::Method::Ndt, cfg);
    EXPECT_TRUE(r.degenerate);
    EXPECT_FALSE(r.remapped);
    EXPECT_FALSE(r.converged);
}

// The closed form of one direction: points on the plane z = 0 give information 1 for z
// translation and 0 for x, y translation, whatever the density.
TEST(AlignDegeneracy, InformationOfAPlaneInClosedForm) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    const std::size_t n = 1000;
    std::mt19937_64 rng(9);
    std::uniform_real_distribution<double> u(-1, 1);
    std::vector<Eigen::Vector3d> pts(n);
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (auto& p : pts) {
        p = {u(rng), u(rng), 0.0};
        centre += p / static_cast<double>(n);
    }
    double var = 0;
    for (const auto& p : pts) var += (p - centre).squaredNorm() / static_cast<double>(n);
    const double L = std::sqrt(var);
    const Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
    for (const auto& p : pts) {
        Vector6d a;
        a << (p - centre).cross(normal) / L, normal;
        H += a * a.transpose();
    }
    const auto c = align::constraint_from_information(H, n, centre, L, 0.02);
    EXPECT_EQ(c.weak_directions, 3);
    // z translation and the two tilts share the plane's information: trace 1 + 1 = 2.
    EXPECT_NEAR(c.information.sum(), 2.0, 1e-9);
    EXPECT_NEAR(c.information(5), 1.0, 0.1);
    // Remapping removes the in-plane part of a step and keeps the rest.
    Vector6d step;
    step << 0.01, -0.02, 0.03, 0.1, 0.2, 0.3;
    const Vector6d kept = align::remap_step(step, c, centre);
    EXPECT_NEAR(kept(kRz), 0.0, 1e-9);
    EXPECT_NEAR(kept(kRx), 0.01, 1e-9);
    EXPECT_NEAR(kept(kRy), -0.02, 1e-9);
    // The centroid's motion in x and y is removed; z is kept.
    const Eigen::Vector3d moved = kept.tail<3>() + kept.head<3>().cross(centre);
    const Eigen::Vector3d wanted = step.tail<3>() + step.head<3>().cross(centre);
    EXPECT_NEAR(moved.x(), 0.0, 1e-9);
    EXPECT_NEAR(moved.y(), 0.0, 1e-9);
    EXPECT_NEAR(moved.z(), wanted.z(), 1e-9);
}
