// The simulator against closed forms: ray casts against analytic intersections, noise statistics
// against the configured model (5-sigma bounds from the sampling distributions), labels on a
// hand-checked scene, determinism, and the scenarios' truth.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <numeric>
#include <set>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/sim/random.hpp"
#include "mapdiff/sim/raycast.hpp"
#include "mapdiff/sim/scenario.hpp"
#include "mapdiff/sim/scene.hpp"
#include "mapdiff/sim/sensors.hpp"

using namespace mapdiff;
using namespace mapdiff::sim;

namespace {

RayCaster caster_of(std::vector<Body> bodies) {
    Scene scene;
    for (auto& b : bodies) scene.add(std::move(b));
    auto c = RayCaster::create(scene, 1);
    EXPECT_TRUE(c.ok());
    return std::move(c).value();
}

Body body(std::int32_t id, TriangleMesh mesh) {
    Body b;
    b.object_id = id;
    b.mesh = std::move(mesh);
    return b;
}

Eigen::Vector3f random_unit(Rng& rng) {
    Eigen::Vector3f v(static_cast<float>(rng.normal()), static_cast<float>(rng.normal()),
                      static_cast<float>(rng.normal()));
    return v.normalized();
}

// Slab intersection of a ray with an axis-aligned box: entry distance, or -1 on a miss.
double ray_box(const Eigen::Vector3d& o,
               const Eigen::Vector3d& d,
               const Eigen::Vector3d& lo,
               const Eigen::Vector3d& hi) {
    double t0 = 0, t1 = 1e30;
    for (int k = 0; k < 3; ++k) {
        double a = (lo[k] - o[k]) / d[k], b = (hi[k] - o[k]) / d[k];
        if (a > b) std::swap(a, b);
        t0 = std::max(t0, a);
        t1 = std::min(t1, b);
    }
    return t0 <= t1 ? t0 : -1;
}

struct Stats {
    double mean = 0, std = 0;
    std::size_t n = 0;
};
Stats stats(const std::vector<double>& v) {
    Stats s;
    s.n = v.size();
    s.mean = std::accumulate(v.begin(), v.end(), 0.0) / s.n;
    double ss = 0;
    for (double x : v) ss += (x - s.mean) * (x - s.mean);
    s.std = std::sqrt(ss / (s.n - 1));
    return s;
}

// Mean and standard deviation of n normal samples agree with (mu, sigma): the sample mean has
// standard error sigma / sqrt(n), the sample std about sigma / sqrt(2 (n - 1)); 5 of each.
void expect_normal(const Stats& s, double mu, double sigma) {
    EXPECT_NEAR(s.mean, mu, 5 * sigma / std::sqrt(static_cast<double>(s.n)));
    EXPECT_NEAR(s.std, sigma, 5 * sigma / std::sqrt(2.0 * (s.n - 1)));
}

// A sensor with `n` rays all along `dir` (an n x 1 row), noise as given.
Sensor beam_sensor(std::size_t n, const Eigen::Vector3f& dir, RangeNoiseConfig noise) {
    Sensor s;
    s.name = "test";
    s.directions.assign(n, dir.normalized());
    s.width = static_cast<std::uint32_t>(n);
    s.height = 1;
    s.noise = noise;
    return s;
}

RangeNoiseConfig noiseless() {
    RangeNoiseConfig n;
    n.min_range_m = 0.0;
    n.max_range_m = 1000.0;
    n.sigma_m = 0.0;
    return n;
}

}  // namespace

TEST(Raycast, PlaneMatchesTheAnalyticDistance) {
    const RayCaster c = caster_of({body(0, quad_mesh({-100, -100, 0}, {200, 0, 0}, {0, 200, 0}))});
    Rng rng(7);
    for (int i = 0; i < 2000; ++i) {
        const Eigen::Vector3f o(static_cast<float>(rng.uniform(-5, 5)),
                                static_cast<float>(rng.uniform(-5, 5)),
                                static_cast<float>(rng.uniform(0.5, 10)));
        Eigen::Vector3f d = random_unit(rng);
        const Hit h = c.cast(o, d);
        if (d.z() >= 0 || o.z() / -d.z() > 50) {
            if (d.z() >= 0) {
                EXPECT_FALSE(h.hit());
            }
            continue;
        }
        ASSERT_TRUE(h.hit());
        EXPECT_NEAR(h.range_m, o.z() / -d.z(), 1e-5 * (o.z() / -d.z()) + 1e-5);
        EXPECT_NEAR(h.normal.z(), 1.0f, 1e-5);
    }
}

TEST(Raycast, SphereMatchesTheAnalyticIntersection) {
    Body b;
    b.object_id = 4;
    const Eigen::Vector3d centre(1, 2, 3);
    const double radius = 0.75;
    b.spheres.push_back({centre.cast<float>(), static_cast<float>(radius)});
    const RayCaster c = caster_of({b});
    Rng rng(8);
    int hits = 0;
    for (int i = 0; i < 5000; ++i) {
        const Eigen::Vector3d o = centre + 3.0 * random_unit(rng).cast<double>();
        // Aim near the centre so about half the rays hit.
        const Eigen::Vector3d d = (centre + 1.0 * random_unit(rng).cast<double>() - o).normalized();
        const double bq = d.dot(o - centre), cq = (o - centre).squaredNorm() - radius * radius;
        const double disc = bq * bq - cq;
        const Hit h = c.cast(o.cast<float>(), d.cast<float>());
        if (disc < 1e-4) {  // clear misses (grazing rays excluded: float rounding decides them)
            if (disc < -1e-4) {
                EXPECT_FALSE(h.hit());
            }
            continue;
        }
        ASSERT_TRUE(h.hit());
        ++hits;
        EXPECT_EQ(h.object_id, 4);
        EXPECT_NEAR(h.range_m, -bq - std::sqrt(disc), 1e-4);
        const Eigen::Vector3d p = o + h.range_m * d;
        EXPECT_NEAR(((p - centre) / radius).dot(h.normal.cast<double>()), 1.0, 1e-3);
    }
    EXPECT_GT(hits, 1000);
}

TEST(Raycast, BoxMatchesTheSlabMethodAndNamesTheObject) {
    const Eigen::Vector3d lo(-0.5, -0.2, 0.0), hi(0.3, 0.6, 0.4);
    const RayCaster c = caster_of({body(9, box_mesh(lo.cast<float>(), hi.cast<float>()))});
    Rng rng(9);
    int hits = 0;
    for (int i = 0; i < 5000; ++i) {
        const Eigen::Vector3d o = 2.5 * random_unit(rng).cast<double>();
        const Eigen::Vector3d d = (0.6 * random_unit(rng).cast<double>() - o).normalized();
        const double t = ray_box(o, d, lo, hi);
        const Hit h = c.cast(o.cast<float>(), d.cast<float>());
        if (t < 0) {
            // A miss by more than float rounding must not hit.
            if (ray_box(o, d, lo - Eigen::Vector3d::Constant(1e-4),
                        hi + Eigen::Vector3d::Constant(1e-4)) < 0) {
                EXPECT_FALSE(h.hit());
            }
            continue;
        }
        if (ray_box(o, d, lo + Eigen::Vector3d::Constant(1e-4),
                    hi - Eigen::Vector3d::Constant(1e-4)) < 0)
            continue;  // grazing an edge
        ASSERT_TRUE(h.hit());
        ++hits;
        EXPECT_EQ(h.object_id, 9);
        EXPECT_NEAR(h.range_m, t, 1e-5);
    }
    EXPECT_GT(hits, 1000);
}

TEST(Raycast, CylinderFacetsStayWithinTheirSagitta) {
    const float r = 0.5f;
    const int segments = 64;
    const RayCaster c =
        caster_of({body(1, cylinder_mesh({0, 0, -1}, {0, 0, 2}, r, segments, true))});
    const double sagitta = r * (1 - std::cos(M_PI / segments));
    for (int i = 0; i < 360; ++i) {
        const double a = i * M_PI / 180.0;
        const Eigen::Vector3f o(static_cast<float>(3 * std::cos(a)),
                                static_cast<float>(3 * std::sin(a)), 0.1f);
        const Hit h = c.cast(o, -Eigen::Vector3f(o.x(), o.y(), 0).normalized());
        ASSERT_TRUE(h.hit());
        EXPECT_LE(h.range_m, 3 - r + sagitta + 1e-5);
        EXPECT_GE(h.range_m, 3 - r - 1e-5);
    }
}

TEST(Scene, PlyMeshWithQuadsIsFannedIntoTriangles) {
    const std::string ascii =
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
        "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    auto m = parse_ply_mesh(ascii, "quad.ply");
    ASSERT_TRUE(m.ok()) << m.error().message;
    EXPECT_EQ(m->vertices.size(), 4u);
    ASSERT_EQ(m->triangles.size(), 2u);
    EXPECT_EQ(m->triangles[1], Eigen::Vector3i(0, 2, 3));
    // The same as binary little endian.
    std::string bin =
        "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
        "property float y\nproperty float z\nelement face 1\n"
        "property list uchar uint vertex_indices\nend_header\n";
    const float v[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
    bin.append(reinterpret_cast<const char*>(v), sizeof v);
    bin.push_back(3);
    const std::uint32_t f[3] = {0, 1, 2};
    bin.append(reinterpret_cast<const char*>(f), sizeof f);
    auto b = parse_ply_mesh(bin, "tri.ply");
    ASSERT_TRUE(b.ok()) << b.error().message;
    EXPECT_EQ(b->triangles.size(), 1u);
    EXPECT_EQ(b->vertices[1], Eigen::Vector3f(1, 0, 0));
    EXPECT_FALSE(parse_ply_mesh(bin.substr(0, bin.size() - 2), "cut.ply").ok());
    EXPECT_FALSE(
        parse_ply_mesh("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                       "property float y\nproperty float z\nelement face 1\n"
                       "property list uchar int vertex_indices\nend_header\n0 0 0\n3 0 1 2\n",
                       "bad.ply")
            .ok());
}

TEST(Noise, RangeNoiseHasTheConfiguredMeanAndSigma) {
    const RayCaster c = caster_of({body(0, quad_mesh({10, -50, -50}, {0, 100, 0}, {0, 0, 100}))});
    RangeNoiseConfig n = noiseless();
    n.sigma_m = 0.01;
    const PointCloud cloud =
        simulate_scan(c, beam_sensor(20000, {1, 0, 0}, n), Eigen::Isometry3d::Identity(), 42, 2);
    ASSERT_EQ(cloud.size(), 20000u);
    std::vector<double> r;
    for (const auto& p : cloud.points) r.push_back(p.norm());
    expect_normal(stats(r), 10.0, 0.01);
}

TEST(Noise, DepthCameraNoiseGrowsWithTheSquareOfDepth) {
    // A wall 3 m ahead of the camera (optical z): every pixel has depth 3, so z has sigma
    // sigma_m + sigma_per_m2 * 9 at every pixel, however far off-axis.
    const RayCaster c = caster_of({body(0, quad_mesh({-50, -50, 3}, {100, 0, 0}, {0, 100, 0}))});
    DepthCameraConfig cfg;
    cfg.noise.dropout_probability = 0;
    cfg.noise.edge_jump_m = 0;
    const Sensor s = make_depth_camera(cfg);
    const PointCloud cloud = simulate_scan(c, s, Eigen::Isometry3d::Identity(), 5, 2);
    ASSERT_EQ(cloud.width, 512u);
    ASSERT_EQ(cloud.height, 424u);
    std::vector<double> z;
    for (const auto& p : cloud.points) {
        ASSERT_TRUE(is_finite(p));
        z.push_back(p.z());
    }
    expect_normal(stats(z), 3.0, cfg.noise.sigma_m + cfg.noise.sigma_per_m2 * 9.0);
}

TEST(Noise, StereoDepthSigmaIsZSquaredOverFocalTimesBaseline) {
    const RayCaster c = caster_of({body(0, quad_mesh({-50, -50, 6}, {100, 0, 0}, {0, 100, 0}))});
    StereoCameraConfig cfg;
    cfg.dropout_probability = 0;
    cfg.edge_jump_m = 0;
    const Sensor s = make_stereo_camera(cfg);
    const PointCloud cloud = simulate_scan(c, s, Eigen::Isometry3d::Identity(), 6, 2);
    std::vector<double> z;
    for (const auto& p : cloud.points)
        if (is_finite(p)) z.push_back(p.z());
    ASSERT_GT(z.size(), cloud.size() * 9 / 10);
    const double sigma = 36.0 * cfg.disparity_sigma_px / (stereo_focal_px(cfg) * cfg.baseline_m);
    expect_normal(stats(z), 6.0, sigma);
}

// The matching window correlates the disparity noise: at every depth the per-pixel sigma is
// still z^2 sigma_d / (f b), and the correlation of two pixels dx apart on a row (inside the
// image) is the window's overlap, 1 - |dx| / W, zero from W on; with W = 1 neighbours are
// independent. A wall fills the image, so every pixel sees the same depth.
TEST(Noise, StereoMatchingWindowCorrelatesTheDepthNoiseByItsOverlap) {
    for (int window : {1, 9})
        for (double depth : {4.0, 8.0}) {
            const RayCaster c = caster_of({body(
                0, quad_mesh({-80, -80, static_cast<float>(depth)}, {160, 0, 0}, {0, 160, 0}))});
            StereoCameraConfig cfg;
            cfg.dropout_probability = 0;
            cfg.edge_jump_m = 0;
            cfg.match_window_px = window;
            const Sensor s = make_stereo_camera(cfg);
            const PointCloud cloud = simulate_scan(c, s, Eigen::Isometry3d::Identity(), 11, 2);
            ASSERT_EQ(cloud.width, 320u);
            const double sigma =
                depth * depth * cfg.disparity_sigma_px / (stereo_focal_px(cfg) * cfg.baseline_m);
            // Errors of the interior pixels (the border's windows are cut by the image).
            const int w = static_cast<int>(cloud.width), h = static_cast<int>(cloud.height);
            const int r = window / 2;
            std::vector<double> e(cloud.size(), std::numeric_limits<double>::quiet_NaN());
            std::vector<double> inner;
            for (int y = r; y < h - r; ++y)
                for (int x = r; x < w - r; ++x) {
                    const auto& p = cloud.points[static_cast<std::size_t>(y * w + x)];
                    ASSERT_TRUE(is_finite(p));
                    e[static_cast<std::size_t>(y * w + x)] = p.z() - depth;
                    inner.push_back(p.z() - depth);
                }
            const auto st = stats(inner);
            // About n / W^2 independent values: the sigma estimate is good to 1/sqrt(2 n / W^2).
            const double n_eff = static_cast<double>(inner.size()) / (window * window);
            EXPECT_NEAR(st.std, sigma, 4.0 * sigma / std::sqrt(2.0 * n_eff))
                << window << " " << depth;
            EXPECT_NEAR(st.mean, 0.0, 4.0 * sigma / std::sqrt(n_eff)) << window << " " << depth;
            for (int dx : {1, 2, 4, 6, 9, 12}) {
                double sum = 0;
                std::size_t pairs = 0;
                for (int y = r; y < h - r; ++y)
                    for (int x = r; x + dx < w - r; ++x) {
                        sum += (e[static_cast<std::size_t>(y * w + x)] - st.mean) *
                               (e[static_cast<std::size_t>(y * w + x + dx)] - st.mean);
                        ++pairs;
                    }
                const double corr = sum / static_cast<double>(pairs) / (st.std * st.std);
                const double expected = std::max(0.0, 1.0 - static_cast<double>(dx) / window);
                EXPECT_NEAR(corr, expected, 4.0 / std::sqrt(n_eff))
                    << "window " << window << " depth " << depth << " dx " << dx;
            }
        }
}

TEST(Noise, DropoutsFollowTheConfiguredProbability) {
    const RayCaster c = caster_of({body(0, quad_mesh({5, -50, -50}, {0, 100, 0}, {0, 0, 100}))});
    RangeNoiseConfig n = noiseless();
    n.dropout_probability = 0.2;
    const std::size_t N = 50000;
    const PointCloud cloud =
        simulate_scan(c, beam_sensor(N, {1, 0, 0}, n), Eigen::Isometry3d::Identity(), 3, 2);
    const double lost = 1.0 - static_cast<double>(cloud.size()) / N;
    EXPECT_NEAR(lost, 0.2, 5 * std::sqrt(0.2 * 0.8 / N));
}

TEST(Noise, GrazingAndOutOfRangeReturnsAreLost) {
    const RayCaster c = caster_of({body(0, quad_mesh({-100, -100, 0}, {200, 0, 0}, {0, 200, 0}))});
    RangeNoiseConfig n = noiseless();
    n.max_incidence_deg = 80;
    n.max_range_m = 20;
    // From 1 m up, a ray 5 deg below horizontal meets the floor at 85 deg incidence: lost; one
    // 20 deg below at 70 deg: kept (range 2.92 m); one 2.5 deg below reaches 22.9 m: lost.
    const Eigen::Isometry3d pose(Eigen::Translation3d(0, 0, 1));
    auto one = [&](double below_deg) {
        const double a = below_deg * M_PI / 180;
        return simulate_scan(c, beam_sensor(1, Eigen::Vector3f(std::cos(a), 0, -std::sin(a)), n),
                             pose, 1, 1)
            .size();
    };
    EXPECT_EQ(one(5), 0u);
    EXPECT_EQ(one(20), 1u);
    n.max_incidence_deg = 90;
    EXPECT_EQ(one(2.5), 0u);
}

TEST(Labels, ExactlyTheReturnsOnTheCubeAreLabelledWithIt) {
    // A 40 cm cube 4 m in front of a wall at 8 m, scanned by a noise-free VLP-16 from 1 m up:
    // a return is the cube's exactly when the ray's slab intersection with the cube exists.
    const Eigen::Vector3d lo(3.8, -0.2, 0.8), hi(4.2, 0.2, 1.2);
    const RayCaster c = caster_of({body(0, quad_mesh({8, -50, -10}, {0, 100, 0}, {0, 0, 20})),
                                   body(5, box_mesh(lo.cast<float>(), hi.cast<float>()))});
    SpinningLidarConfig cfg = spinning_lidar(LidarModel::Vlp16);
    cfg.noise = noiseless();
    const Sensor s = make_spinning_lidar(cfg);
    const Eigen::Isometry3d pose(Eigen::Translation3d(0, 0, 1));
    const PointCloud cloud = simulate_scan(c, s, pose, 1, 2);
    const auto ids = cloud.field("object_id")->as<std::int32_t>();
    std::size_t expected_on_cube = 0, on_cube = 0;
    for (const auto& d : s.directions) {
        const double t = ray_box({0, 0, 1}, d.cast<double>(), lo, hi);
        expected_on_cube += t >= 0;
    }
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        const Eigen::Vector3d d = cloud.points[i].cast<double>().normalized();
        const bool cube = ray_box({0, 0, 1}, d, lo, hi) >= 0;
        EXPECT_EQ(ids[i] == 5, cube) << i;
        on_cube += ids[i] == 5;
    }
    EXPECT_EQ(on_cube, expected_on_cube);
    EXPECT_GT(on_cube, 50u);
}

TEST(Sensors, BeamTablesMatchTheDataSheets) {
    auto vlp = beam_elevations_deg(LidarModel::Vlp16);
    ASSERT_EQ(vlp.size(), 16u);
    EXPECT_DOUBLE_EQ(vlp.front(), -15);
    EXPECT_DOUBLE_EQ(vlp.back(), 15);
    auto hdl32 = beam_elevations_deg(LidarModel::Hdl32e);
    ASSERT_EQ(hdl32.size(), 32u);
    EXPECT_NEAR(hdl32.back(), 10.67, 0.01);
    auto hdl64 = beam_elevations_deg(LidarModel::Hdl64e);
    ASSERT_EQ(hdl64.size(), 64u);
    EXPECT_NEAR(*std::max_element(hdl64.begin(), hdl64.end()), 2.0, 1e-9);
    EXPECT_NEAR(*std::min_element(hdl64.begin(), hdl64.end()), -24.83, 0.01);
    auto os1 = beam_elevations_deg(LidarModel::Os1_128);
    ASSERT_EQ(os1.size(), 128u);
    EXPECT_NEAR(os1.front(), -22.5, 1e-9);
    EXPECT_NEAR(os1.back(), 22.5, 1e-9);
    const Sensor v = make_spinning_lidar(spinning_lidar(LidarModel::Vlp16));
    EXPECT_EQ(v.width, 1808u);  // 0.2 deg at 600 rpm
    EXPECT_EQ(v.height, 16u);
    const Sensor utm = make_line_scanner(utm30lx());
    EXPECT_EQ(utm.width, 1081u);  // 270 deg at 0.25
    EXPECT_EQ(utm.height, 120u);  // 40 lines/s for 3 s
    const Sensor lms = make_line_scanner(lms200());
    EXPECT_EQ(lms.width, 361u);
}

TEST(Scenario, UnknownNamesAndParametersAreErrors) {
    EXPECT_FALSE(simulate_scenario("moon", 1, {}, {}).ok());
    auto bad = simulate_scenario("hall", 1, {{"no_such_key", "1"}}, {});
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("no_such_key"), std::string::npos);
    EXPECT_FALSE(simulate_scenario("hall", 1, {{"speed_m_s", "fast"}}, {}).ok());
    EXPECT_FALSE(simulate_scenario("office", 1, {{"sensor", "sonar"}}, {}).ok());
}

TEST(Scenario, HallTruthIsConsistentWithTheObjects) {
    const ScenarioSettings small{{"tls_step_deg", "1.0"}, {"frames", "6"}, {"speed_m_s", "4"}};
    auto sim = simulate_scenario("hall", 11, small, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_EQ(sim->objects.size(), 8u);
    std::multiset<float> sizes;
    for (const auto& o : sim->objects) {
        sizes.insert(o.size_m.x());
        EXPECT_EQ(o.kind, ChangeKind::Appeared);
        EXPECT_FALSE(o.reference_box.valid());
        EXPECT_NEAR(o.current_box.min.z(), 0.0f, 1e-6);
    }
    EXPECT_EQ(sizes.count(0.1f), 2u);
    EXPECT_EQ(sizes.count(0.4f), 2u);
    EXPECT_EQ(sim->stations.size(), 8u);
    // Nothing was removed: no reference point is changed, all are static structure.
    for (std::uint8_t c : change_labels(sim->reference)) ASSERT_EQ(c, 0);
    ASSERT_EQ(sim->scans.size(), 6u);
    std::size_t changed = 0;
    for (const auto& scan : sim->scans) {
        EXPECT_EQ(scan.cloud.width, 512u);
        EXPECT_EQ(scan.cloud.height, 424u);
        const auto ids = scan.cloud.field("object_id")->as<std::int32_t>();
        const auto change = change_labels(scan.cloud);
        for (std::size_t i = 0; i < scan.cloud.size(); ++i) {
            ASSERT_EQ(change[i], ids[i] > 0 ? 1 : 0);
            if (ids[i] <= 0) continue;
            ++changed;
            // A changed point lies on its cube's ray: its own ray or a neighbouring pixel's (a
            // flying pixel between the cube and what is behind it) met the cube, so the ray
            // through it passes within a pixel (under 2 cm at 4.5 m) of the cube's box.
            const Eigen::Vector3d o = scan.true_pose.translation();
            const Eigen::Vector3d d =
                (scan.true_pose.linear() * scan.cloud.points[i].cast<double>()).normalized();
            const Box3& b = sim->objects[static_cast<std::size_t>(ids[i] - 1)].current_box;
            const Eigen::Vector3d grow = Eigen::Vector3d::Constant(0.02);
            EXPECT_GE(ray_box(o, d, b.min.cast<double>() - grow, b.max.cast<double>() + grow), 0);
        }
    }
    EXPECT_GT(changed, 0u);
    // The estimated poses differ from the truth by about the configured 7 cm per axis.
    double sq = 0;
    for (const auto& s : sim->scans)
        sq += (s.estimated_pose.translation() - s.true_pose.translation()).squaredNorm();
    EXPECT_LT(std::sqrt(sq / sim->scans.size()), 0.5);
    EXPECT_GT(sq, 0.0);
}

TEST(Scenario, DeterministicForASeedAndIndependentOfThreads) {
    const ScenarioSettings small{{"sweep_period_s", "0.5"}};
    RunContext one, two;
    one.threads = 1;
    two.threads = 2;
    auto a = simulate_scenario("office", 5, small, one);
    auto b = simulate_scenario("office", 5, small, two);
    auto c = simulate_scenario("office", 6, small, one);
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    EXPECT_EQ(a->reference.points, b->reference.points);
    ASSERT_EQ(a->scans.size(), 3u);
    for (std::size_t i = 0; i < 3; ++i) {
        EXPECT_EQ(a->scans[i].cloud.points, b->scans[i].cloud.points);
        EXPECT_TRUE(a->scans[i].estimated_pose.isApprox(b->scans[i].estimated_pose));
        // Each novelty is in its own scan and only there.
        EXPECT_EQ(a->objects[i].scans, std::vector<int>{static_cast<int>(i)});
        std::set<std::int32_t> ids;
        for (std::int32_t id : a->scans[i].cloud.field("object_id")->as<std::int32_t>())
            ids.insert(id);
        EXPECT_TRUE(ids.count(static_cast<std::int32_t>(i + 1)))
            << "novelty " << i + 1 << " not seen";
        for (std::int32_t id : ids) EXPECT_TRUE(id == 0 || id == static_cast<std::int32_t>(i + 1));
    }
    EXPECT_NE(a->reference.points, c->reference.points);
}

TEST(Scenario, RoadHasFourBoxesSeenByTheStereoCamera) {
    auto sim = simulate_scenario("road", 2, {{"tls_step_deg", "1.5"}, {"frames", "40"}}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_EQ(sim->objects.size(), 4u);
    EXPECT_EQ(sim->objects[2].size_m, Eigen::Vector3f(0.8f, 0.15f, 0.6f));
    std::set<std::int32_t> seen;
    for (const auto& s : sim->scans)
        for (std::int32_t id : s.cloud.field("object_id")->as<std::int32_t>())
            if (id > 0) seen.insert(id);
    EXPECT_EQ(seen.size(), 4u);
}

TEST(Scenario, AMovedObjectIsChangedInBothDirections) {
    auto sim = simulate_scenario(
        "road", 3, {{"tls_step_deg", "1.0"}, {"frames", "30"}, {"moved_car", "1"}}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_EQ(sim->objects.size(), 5u);
    const ObjectTruth& car = sim->objects[4];
    EXPECT_EQ(car.kind, ChangeKind::Moved);
    ASSERT_TRUE(car.reference_box.valid() && car.current_box.valid());
    // Reference: changed exactly on the car's old place; scans: on the boxes and its new place.
    const auto ref_ids = sim->reference.field("object_id")->as<std::int32_t>();
    const auto ref_change = change_labels(sim->reference);
    std::size_t gone = 0;
    for (std::size_t i = 0; i < ref_ids.size(); ++i) {
        ASSERT_EQ(ref_change[i], ref_ids[i] == 5 ? 1 : 0);
        gone += ref_change[i];
        ASSERT_TRUE(ref_ids[i] == 0 || ref_ids[i] == 5);  // the boxes were not there yet
    }
    EXPECT_GT(gone, 100u);
    std::size_t car_now = 0;
    for (const auto& s : sim->scans) {
        const auto ids = s.cloud.field("object_id")->as<std::int32_t>();
        const auto change = change_labels(s.cloud);
        for (std::size_t i = 0; i < ids.size(); ++i) {
            ASSERT_EQ(change[i], ids[i] > 0 ? 1 : 0);
            car_now += ids[i] == 5;
        }
    }
    EXPECT_GT(car_now, 100u);
}

TEST(Truth, VoxelsAreChangedWhenAnyChangedPointFallsInThem) {
    PointCloud cloud;
    cloud.points = {
        {0.05f, 0.05f, 0.05f}, {0.15f, 0.05f, 0.05f}, {0.18f, 0.02f, 0.01f}, {-0.05f, 0.0f, 0.0f}};
    cloud.width = 4;
    const std::vector<std::uint8_t> change{0, 1, 0, 0};
    const auto v = truth_voxels(cloud, change, 0.1);
    ASSERT_EQ(v.size(), 3u);
    const VoxelTruth* a = v.find({1, 0, 0});
    ASSERT_NE(a, nullptr);
    EXPECT_EQ(a->points, 2u);
    EXPECT_TRUE(a->changed());
    EXPECT_FALSE(v.find({0, 0, 0})->changed());
    EXPECT_NE(v.find({-1, 0, 0}), nullptr);
}

// ---- ground labels, the spinning 2D scanner, plant and street ---------------------------------

TEST(Labels, GroundIsTheFloorSeenFromAboveAndNothingElse) {
    // A floor (a ground body) and a 40 cm box standing on it, a deck plate of a ground body
    // overhead, scanned by a noise-free spinning UTM-30LX 1 m above the floor: exactly the
    // returns whose ray meets the floor plane before the box are ground, and the box's returns
    // are exactly those whose ray meets the box (slab test).
    Body floor = body(0, quad_mesh({-20, -20, 0}, {40, 0, 0}, {0, 40, 0}));
    floor.ground = true;
    Body deck = body(0, quad_mesh({-20, -20, 3}, {0, 40, 0}, {40, 0, 0}));
    deck.ground = true;  // seen from below: not ground
    const Eigen::Vector3d lo(1.8, -0.2, 0.0), hi(2.2, 0.2, 0.4);
    const RayCaster c =
        caster_of({floor, deck, body(3, box_mesh(lo.cast<float>(), hi.cast<float>()))});
    EXPECT_TRUE(c.has_ground());
    LineScannerConfig cfg = utm30lx();
    cfg.sweep = SweepMode::Spin;
    cfg.sweep_min_deg = 0;
    cfg.sweep_max_deg = 180;
    cfg.sweep_period_s = 1.0;
    cfg.noise = noiseless();
    const Sensor s = make_line_scanner(cfg);
    // Half a turn of a 270 deg scanner covers every direction but a 45 deg cone below.
    for (const auto& d : s.directions) EXPECT_GE(d.z(), -std::cos(std::numbers::pi / 4) - 1e-5);
    const Eigen::Vector3d o(0, 0, 1);
    const PointCloud cloud = simulate_scan(c, s, Eigen::Isometry3d(Eigen::Translation3d(o)), 1, 2);
    const auto ids = cloud.field("object_id")->as<std::int32_t>();
    ASSERT_NE(cloud.field("ground"), nullptr);
    const auto ground = cloud.field("ground")->as<std::uint8_t>();
    std::size_t on_box = 0, expected_on_box = 0, on_ground = 0;
    for (const auto& d : s.directions) expected_on_box += ray_box(o, d.cast<double>(), lo, hi) >= 0;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        const Eigen::Vector3d d = cloud.points[i].cast<double>().normalized();
        const bool box = ray_box(o, d, lo, hi) >= 0;
        EXPECT_EQ(ids[i] == 3, box) << i;
        EXPECT_EQ(ground[i] == 1, !box && d.z() < 0) << i;
        on_box += ids[i] == 3;
        on_ground += ground[i];
    }
    EXPECT_EQ(on_box, expected_on_box);
    EXPECT_GT(on_box, 100u);
    EXPECT_GT(on_ground, 1000u);
    // Scenes without ground bodies keep their old fields.
    const RayCaster plain = caster_of({body(0, quad_mesh({-20, -20, 0}, {40, 0, 0}, {0, 40, 0}))});
    EXPECT_FALSE(plain.has_ground());
    EXPECT_EQ(
        simulate_scan(plain, s, Eigen::Isometry3d(Eigen::Translation3d(o)), 1, 1).field("ground"),
        nullptr);
}

namespace {

std::size_t count_kind(const Simulation& sim, ChangeKind k) {
    return static_cast<std::size_t>(std::count_if(
        sim.objects.begin(), sim.objects.end(), [&](const ObjectTruth& o) { return o.kind == k; }));
}

// The merged reference is the per-station scans moved by their poses, concatenated in order.
void expect_reference_is_its_scans(const Simulation& sim) {
    ASSERT_EQ(sim.reference_scans.size(), sim.stations.size());
    ASSERT_EQ(sim.station_times_s.size(), sim.stations.size());
    std::size_t at = 0;
    const auto ids = sim.reference.field("object_id")->as<std::int32_t>();
    const auto change = change_labels(sim.reference);
    for (std::size_t s = 0; s < sim.stations.size(); ++s) {
        const PointCloud w = transformed(sim.reference_scans[s], sim.stations[s]);
        const auto local_ids = sim.reference_scans[s].field("object_id")->as<std::int32_t>();
        const auto local_change = change_labels(sim.reference_scans[s]);
        ASSERT_LE(at + w.size(), sim.reference.size());
        for (std::size_t i = 0; i < w.size(); ++i, ++at) {
            ASSERT_EQ(w.points[i], sim.reference.points[at]);
            ASSERT_EQ(local_ids[i], ids[at]);
            ASSERT_EQ(local_change[i], change[at]);
        }
    }
    EXPECT_EQ(at, sim.reference.size());
}

// Every point labelled with an object lies on a ray that passes within `slack_rad` of the
// object's box for that epoch (its own ray met it, or a neighbour's did: a mixed pixel, whose
// range may be half the neighbour's, hence twice the angular step), and its
// change label is its object's: on the reference, removed or moved; on scans, appeared or moved.
void expect_labels_follow_the_objects(const Simulation& sim, double slack_rad) {
    std::map<std::int32_t, const ObjectTruth*> by_id;
    for (const auto& o : sim.objects) by_id[o.id] = &o;
    auto check = [&](const PointCloud& cloud, const Eigen::Isometry3d& pose, bool reference) {
        const auto ids = cloud.field("object_id")->as<std::int32_t>();
        const auto change = change_labels(cloud);
        for (std::size_t i = 0; i < cloud.size(); ++i) {
            if (ids[i] <= 0) {
                ASSERT_EQ(change[i], 0);
                continue;
            }
            const ObjectTruth& o = *by_id.at(ids[i]);
            const bool changed =
                reference ? o.kind != ChangeKind::Appeared : o.kind != ChangeKind::Removed;
            ASSERT_TRUE(changed) << o.name;
            ASSERT_EQ(change[i], 1);
            const Box3& b = reference ? o.reference_box : o.current_box;
            ASSERT_TRUE(b.valid());
            const Eigen::Vector3d p = cloud.points[i].cast<double>();
            const Eigen::Vector3d d = (pose.linear() * p).normalized();
            const Eigen::Vector3d grow = Eigen::Vector3d::Constant(p.norm() * slack_rad + 0.02);
            EXPECT_GE(ray_box(pose.translation(), d, b.min.cast<double>() - grow,
                              b.max.cast<double>() + grow),
                      0)
                << o.name;
        }
    };
    for (std::size_t s = 0; s < sim.stations.size(); ++s)
        check(sim.reference_scans[s], sim.stations[s], true);
    for (const auto& scan : sim.scans) check(scan.cloud, scan.true_pose, false);
}

// Ids seen per epoch.
std::set<std::int32_t> seen_ids(const std::vector<PointCloud>& clouds) {
    std::set<std::int32_t> out;
    for (const auto& c : clouds)
        for (std::int32_t id : c.field("object_id")->as<std::int32_t>())
            if (id > 0) out.insert(id);
    return out;
}

std::vector<PointCloud> scan_clouds(const Simulation& sim) {
    std::vector<PointCloud> out;
    for (const auto& s : sim.scans) out.push_back(s.cloud);
    return out;
}

const ScenarioSettings kSmallPlant{
    {"sweep_period_s", "1"}, {"speed_m_s", "5"}, {"reference_spacing_m", "6"}};

}  // namespace

TEST(Scenario, PlantObjectsAppearDisappearAndMoveWithExactLabels) {
    auto sim = simulate_scenario("plant", 3, kSmallPlant, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_EQ(sim->objects.size(), 16u);
    EXPECT_EQ(count_kind(*sim, ChangeKind::Appeared), 7u);
    EXPECT_EQ(count_kind(*sim, ChangeKind::Removed), 5u);
    EXPECT_EQ(count_kind(*sim, ChangeKind::Moved), 4u);
    std::size_t small = 0;
    for (const auto& o : sim->objects) {
        small += o.size_m.maxCoeff() < 0.5f;
        EXPECT_EQ(o.reference_box.valid(), o.kind != ChangeKind::Appeared) << o.name;
        EXPECT_EQ(o.current_box.valid(), o.kind != ChangeKind::Removed) << o.name;
        // Standing on the floor or on the deck (round things on their facets, ladder legs
        // sunk by their radius).
        const Box3& b = o.kind == ChangeKind::Appeared ? o.current_box : o.reference_box;
        EXPECT_TRUE(std::abs(b.min.z()) < 0.02 || std::abs(b.min.z() - 4.0f) < 0.02)
            << o.name << " " << b.min.z();
    }
    EXPECT_GE(small, 5u);
    EXPECT_EQ(sim->reference_sensor, "utm30lx");
    // 125.7 m of patrol (78.7 m on the floor, 10 m to and up the stairs, 37 m on the deck) at
    // 5 m per scan; the reference stops every 6 m from 3 m on.
    EXPECT_EQ(sim->scans.size(), 26u);
    EXPECT_EQ(sim->stations.size(), 21u);
    expect_reference_is_its_scans(*sim);
    // Angular steps: 0.25 deg along a line, 180 deg / 40 lines between lines.
    expect_labels_follow_the_objects(*sim, 2 * 4.7 * std::numbers::pi / 180.0);
    // Every object is seen in the epochs it is in.
    const auto ref_seen = seen_ids(sim->reference_scans);
    const auto now_seen = seen_ids(scan_clouds(*sim));
    for (const auto& o : sim->objects) {
        if (o.kind != ChangeKind::Appeared) {
            EXPECT_TRUE(ref_seen.count(o.id)) << o.name;
        }
        if (o.kind != ChangeKind::Removed) {
            EXPECT_TRUE(now_seen.count(o.id)) << o.name;
        }
    }
    // Ground: the floor, the grating and the treads, all static structure; their heights are
    // 0 (floor), 4 m (deck) or a tread's, but for mixed pixels at edges (the grating's).
    std::size_t ground = 0, level = 0;
    for (std::size_t s = 0; s < sim->stations.size(); ++s) {
        const PointCloud& c = sim->reference_scans[s];
        const auto g = c.field("ground")->as<std::uint8_t>();
        const auto ids = c.field("object_id")->as<std::int32_t>();
        for (std::size_t i = 0; i < c.size(); ++i) {
            if (!g[i]) continue;
            ++ground;
            ASSERT_EQ(ids[i], 0);
            const double z = (sim->stations[s] * c.points[i].cast<double>()).z();
            level += std::abs(z - std::round(z / 0.2) * 0.2) < 0.05;  // noise 1 cm
        }
    }
    EXPECT_GT(ground, 10000u);
    EXPECT_GT(level, 0.97 * ground);
}

TEST(Scenario, PlantScansAreRealisticAndTheUpperPatrolStaysOnTheDeck) {
    auto sim = simulate_scenario(
        "plant", 1, {{"patrol", "upper"}, {"frames", "2"}, {"reference_spacing_m", "30"}}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_EQ(sim->scans.size(), 2u);
    for (const auto& s : sim->scans) {
        EXPECT_NEAR(s.true_pose.translation().z(), 4.6, 1e-9);
        // 1081 beams x 120 lines, most of them return indoors.
        EXPECT_GT(s.cloud.size(), 90000u);
        EXPECT_LE(s.cloud.size(), 1081u * 120u);
    }
    EXPECT_FALSE(simulate_scenario("plant", 1, {{"patrol", "roof"}}, {}).ok());
    EXPECT_FALSE(simulate_scenario("plant", 1, {{"sensor", "kinect"}}, {}).ok());
}

TEST(Scenario, PlantIsDeterministicForASeedAndIndependentOfThreads) {
    RunContext one, two;
    one.threads = 1;
    two.threads = 2;
    const ScenarioSettings s{
        {"sweep_period_s", "0.5"}, {"frames", "2"}, {"reference_spacing_m", "40"}};
    auto a = simulate_scenario("plant", 8, s, one);
    auto b = simulate_scenario("plant", 8, s, two);
    auto c = simulate_scenario("plant", 9, s, one);
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    EXPECT_EQ(a->reference.points, b->reference.points);
    EXPECT_EQ(a->scans[1].cloud.points, b->scans[1].cloud.points);
    EXPECT_NE(a->reference.points, c->reference.points);
    EXPECT_TRUE(a->objects[3].current_box.min.isApprox(b->objects[3].current_box.min));
}

namespace {
const ScenarioSettings kSmallStreet{{"lidar", "vlp16"},
                                    {"length_m", "60"},
                                    {"frames", "12"},
                                    {"speed_m_s", "50"},
                                    {"reference_spacing_m", "6"}};
}

TEST(Scenario, StreetCarsAndPedestriansChangeWithExactLabels) {
    auto sim = simulate_scenario("street", 5, kSmallStreet, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    // 3 cars leave, 3 arrive, 2 move; 2 pedestrians leave, 3 arrive, 2 move.
    ASSERT_EQ(sim->objects.size(), 15u);
    EXPECT_EQ(count_kind(*sim, ChangeKind::Appeared), 6u);
    EXPECT_EQ(count_kind(*sim, ChangeKind::Removed), 5u);
    EXPECT_EQ(count_kind(*sim, ChangeKind::Moved), 4u);
    std::set<std::int32_t> ids;
    for (const auto& o : sim->objects) {
        EXPECT_TRUE(o.shape == "car" || o.shape == "person");
        EXPECT_TRUE(ids.insert(o.id).second);
        if (o.kind == ChangeKind::Moved) {  // somewhere else now
            EXPECT_GT((o.reference_box.min - o.current_box.min).head<2>().norm(), 1.0f);
        }
    }
    EXPECT_EQ(sim->reference_sensor, "vlp16");
    EXPECT_EQ(sim->stations.size(), 11u);
    ASSERT_EQ(sim->scans.size(), 12u);
    // 5 m per turn at 50 m/s and 600 rpm.
    EXPECT_NEAR(sim->scans[3].true_pose.translation().x(), 15.0, 1e-9);
    EXPECT_NEAR(sim->scans[3].time_s, 0.3, 1e-9);
    expect_reference_is_its_scans(*sim);
    // VLP-16: 0.2 deg azimuth, 2 deg between beams.
    expect_labels_follow_the_objects(*sim, 2 * 2.1 * std::numbers::pi / 180.0);
    const auto now_seen = seen_ids(scan_clouds(*sim));
    std::size_t cars_now = 0;
    for (const auto& o : sim->objects)
        if (o.kind != ChangeKind::Removed && o.shape == "car") cars_now += now_seen.count(o.id);
    EXPECT_GE(cars_now, 4u);  // of 5 (a car behind another may hide)
    // Ground returns are on the road (z 0) or a sidewalk (z 0.15), but for mixed pixels.
    for (const auto& s : sim->scans) {
        const auto g = s.cloud.field("ground")->as<std::uint8_t>();
        std::size_t n = 0, level = 0;
        for (std::size_t i = 0; i < s.cloud.size(); ++i) {
            if (!g[i]) continue;
            ++n;
            const double z = (s.true_pose * s.cloud.points[i].cast<double>()).z();
            level += std::abs(z) < 0.06 || std::abs(z - 0.15) < 0.06;
        }
        EXPECT_GT(n, s.cloud.size() / 10);  // 8 of the VLP-16 rings look down
        EXPECT_GT(level, 0.97 * n);
    }
}

TEST(Scenario, StreetIsDeterministicAndChecksItsCounts) {
    auto a = simulate_scenario("street", 2, kSmallStreet, {});
    auto b = simulate_scenario("street", 2, kSmallStreet, {});
    auto c = simulate_scenario("street", 3, kSmallStreet, {});
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    EXPECT_EQ(a->reference.points, b->reference.points);
    EXPECT_EQ(a->scans[4].cloud.points, b->scans[4].cloud.points);
    EXPECT_NE(a->scans[4].cloud.points, c->scans[4].cloud.points);
    ScenarioSettings crowded = kSmallStreet;
    crowded.push_back({"cars_appeared", "40"});
    EXPECT_FALSE(simulate_scenario("street", 2, crowded, {}).ok());
    EXPECT_FALSE(simulate_scenario("street", 2, {{"lidar", "hdl128"}}, {}).ok());
    // The HDL-64E at 600 rpm: 64 x 2083 rays a turn.
    auto hdl = simulate_scenario("street", 2,
                                 {{"length_m", "30"},
                                  {"frames", "1"},
                                  {"reference_spacing_m", "40"},
                                  {"cars_removed", "1"},
                                  {"cars_appeared", "1"},
                                  {"cars_moved", "0"}},
                                 {});
    ASSERT_TRUE(hdl.ok()) << hdl.error().message;
    EXPECT_GT(hdl->scans[0].cloud.size(), 80000u);
    EXPECT_LE(hdl->scans[0].cloud.size(), 64u * 2083u);
}

TEST(Scenario, EveryScenarioKeepsItsReferenceScans) {
    auto sim = simulate_scenario("road", 1, {{"tls_step_deg", "2"}, {"frames", "2"}}, {});
    ASSERT_TRUE(sim.ok());
    EXPECT_EQ(sim->reference_scans.size(), 3u);
    expect_reference_is_its_scans(*sim);
    EXPECT_EQ(sim->reference.field("ground"), nullptr);  // unchanged fields
}

TEST(Sensors, AMovingScanIsCastLineByLineFromWhereTheSensorWas) {
    // A wall at x = 5 m; a noise-free tilting LMS-200 moving 1 m towards it during its sweep.
    // Each line keeps its points in the sensor frame of its moment: x = 5 - (distance moved).
    const RayCaster c = caster_of({body(0, quad_mesh({5, -50, -50}, {0, 0, 100}, {0, 100, 0}))});
    LineScannerConfig cfg = lms200();
    cfg.sweep_period_s = 0.4;  // 15 lines
    cfg.noise = noiseless();
    const Sensor s = make_line_scanner(cfg);
    const Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
    const Eigen::Isometry3d end(Eigen::Translation3d(1, 0, 0));
    const PointCloud moving = simulate_moving_scan(c, s, start, end, 1, 2);
    const PointCloud still = simulate_scan(c, s, start, 1, 2);
    ASSERT_GT(moving.size(), 1000u);
    float lo = 10, hi = 0, previous = 10;
    for (const auto& p : moving.points) {
        EXPECT_LE(p.x(), previous + 1e-3f);  // rows in time order
        previous = p.x();
        lo = std::min(lo, p.x());
        hi = std::max(hi, p.x());
    }
    EXPECT_NEAR(hi, 5.0f, 1e-3f);
    EXPECT_NEAR(lo, 4.0f, 1e-3f);
    for (const auto& p : still.points) EXPECT_NEAR(p.x(), 5.0f, 1e-3f);
    auto a = simulate_scenario("plant", 4, {{"frames", "2"}, {"reference_spacing_m", "60"}}, {});
    auto b = simulate_scenario(
        "plant", 4, {{"frames", "2"}, {"reference_spacing_m", "60"}, {"sweep_motion", "1"}}, {});
    ASSERT_TRUE(a.ok() && b.ok()) << b.error().message;
    EXPECT_NE(a->scans[1].cloud.points, b->scans[1].cloud.points);
    EXPECT_TRUE(a->scans[1].true_pose.isApprox(b->scans[1].true_pose));
    EXPECT_NEAR(static_cast<double>(b->scans[1].cloud.size()), a->scans[1].cloud.size(), 3000.0);
}
