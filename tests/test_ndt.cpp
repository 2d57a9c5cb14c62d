// ndt-sdp, ndt-l2 and ndt-class: cell statistics against brute force, classification of synthetic
// shapes, overlap and voting on hand-checked grids, closed forms, the model file, and the demo
// scene's exact truth.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/methods/ndt_class.hpp"
#include "mapdiff/methods/ndt_l2.hpp"
#include "mapdiff/methods/ndt_map.hpp"
#include "mapdiff/methods/ndt_sdp.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/demo_scene.hpp"

using namespace mapdiff;

namespace {

PointCloud cloud_of(std::vector<Eigen::Vector3f> pts) {
    PointCloud c;
    c.points = std::move(pts);
    c.width = static_cast<std::uint32_t>(c.points.size());
    return c;
}

struct Brute {
    Eigen::Vector3d mean;
    Eigen::Matrix3d cov;
    std::size_t n;
};

// Mean and sample covariance of the points in each voxel, two passes, straight from the
// definitions (Silva Filho et al. eq. 13).
std::map<std::tuple<int, int, int>, Brute> brute_cells(const std::vector<Eigen::Vector3f>& pts,
                                                       double s,
                                                       const Eigen::Vector3d& shift) {
    std::map<std::tuple<int, int, int>, std::vector<Eigen::Vector3d>> groups;
    for (const auto& p : pts) {
        const Eigen::Vector3d q = p.cast<double>() - shift;
        groups[{static_cast<int>(std::floor(q.x() / s)), static_cast<int>(std::floor(q.y() / s)),
                static_cast<int>(std::floor(q.z() / s))}]
            .push_back(p.cast<double>());
    }
    std::map<std::tuple<int, int, int>, Brute> out;
    for (const auto& [k, g] : groups) {
        Eigen::Vector3d m = Eigen::Vector3d::Zero();
        for (const auto& p : g) m += p;
        m /= static_cast<double>(g.size());
        Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
        for (const auto& p : g) c += (p - m) * (p - m).transpose();
        if (g.size() > 1) c /= static_cast<double>(g.size() - 1);
        out[k] = {m, c, g.size()};
    }
    return out;
}

std::vector<Eigen::Vector3f> random_points(std::size_t n, float extent, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-extent, extent);
    std::vector<Eigen::Vector3f> pts(n);
    for (auto& p : pts) p = {u(rng), u(rng), 0.3f * u(rng)};
    return pts;
}

// Points on a shape in a 0.4 m voxel centred at (0.2, 0.2, 0.2): a filled cube, a square sheet
// (normal `n`), or a line segment (direction `v`).
std::vector<Eigen::Vector3f> shape_points(ndt_class::Shape shape,
                                          const Eigen::Vector3f& axis,
                                          std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-0.15f, 0.15f);
    std::normal_distribution<float> noise(0.0f, 0.002f);
    const Eigen::Vector3f c(0.2f, 0.2f, 0.2f);
    const Eigen::Vector3f a = axis.normalized();
    const Eigen::Vector3f b = a.unitOrthogonal(), e = a.cross(b);
    std::vector<Eigen::Vector3f> pts(300);
    for (auto& p : pts) {
        const Eigen::Vector3f r(noise(rng), noise(rng), noise(rng));
        if (shape == ndt_class::Shape::Sphere)
            p = c + Eigen::Vector3f(u(rng), u(rng), u(rng));
        else if (shape == ndt_class::Shape::Sheet)
            p = c + b * u(rng) + e * u(rng) + r;  // normal a
        else
            p = c + a * u(rng) + r;  // direction a
    }
    return pts;
}

}  // namespace

TEST(NdtCells, VoxeliseMatchesBruteForce) {
    const auto pts = random_points(4000, 1.0f, 3);
    const double s = 0.3;
    const ndt::ScanCells cells = ndt::voxelise(cloud_of(pts), s, 6, 0.01);
    const auto brute = brute_cells(pts, s, Eigen::Vector3d::Zero());
    ASSERT_EQ(cells.cells.size(), brute.size());
    for (std::size_t v = 0; v < cells.cells.size(); ++v) {
        const VoxelKey k = cells.cells.keys()[v];
        const Brute& b = brute.at({k.x, k.y, k.z});
        const NdtCell& c = cells.cells.cells()[v];
        ASSERT_EQ(c.count, b.n);
        EXPECT_LT((c.mean - b.mean).norm(), 1e-6);
        if (b.n >= 6) {
            EXPECT_LT((c.covariance - b.cov).norm(), 1e-6 * (1 + b.cov.norm()));
            // Eigenpairs reproduce the covariance; the inverse inverts the regularised one.
            const Eigen::Matrix3d re =
                c.eigenvectors * c.eigenvalues.asDiagonal() * c.eigenvectors.transpose();
            EXPECT_LT((re - b.cov).norm(), 1e-6 * (1 + b.cov.norm()));
            const Eigen::Vector3d lr = c.eigenvalues.cwiseMax(0.01 * c.eigenvalues(2));
            const Eigen::Matrix3d reg =
                c.eigenvectors * lr.asDiagonal() * c.eigenvectors.transpose();
            EXPECT_LT((reg * c.inverse - Eigen::Matrix3d::Identity()).norm(), 1e-6);
        }
    }
    for (std::size_t i = 0; i < pts.size(); ++i) {
        const VoxelKey k = cells.cells.keys()[cells.point_voxel[i]];
        EXPECT_TRUE(k == voxel_key(pts[i], static_cast<float>(1.0 / s)));
    }
}

// ndt::voxelise against the definitions, on clouds that exercise what the grouping could get
// wrong: negative coordinates (floor, not truncation), points exactly on voxel faces (the
// float key decides; the brute force uses the same voxel_key), NaN points, voxels revisited
// far apart in point order, and a far outlier that forces the hash instead of the dense box.
// Brute force: group by key in a std::map, then mean and covariance in long double, two passes.
TEST(NdtCells, VoxeliseMatchesLongDoubleBruteForce) {
    for (std::uint32_t seed : {1u, 2u, 3u}) {
        for (bool outlier : {false, true}) {
            const double s = seed == 2 ? 0.25 : 0.4;
            const float inv = static_cast<float>(1.0 / s);
            std::mt19937 rng(seed);
            // Drawn in double, then rounded: near zero a float keeps all its bits, as the points
            // of a frame near the sensor do (a float draw would be a multiple of ulp(3)).
            std::uniform_real_distribution<double> u(-3.0, 3.0);
            std::uniform_int_distribution<int> face(-7, 7);
            std::vector<Eigen::Vector3f> pts(20000);
            for (std::size_t i = 0; i < pts.size(); ++i) {
                pts[i] = Eigen::Vector3d(u(rng), u(rng), 0.5 * u(rng)).cast<float>();
                if (i % 5 == 0)  // on a face along x (and every third also along y)
                    pts[i].x() = static_cast<float>(face(rng) * s);
                if (i % 15 == 0) pts[i].y() = static_cast<float>(face(rng) * s);
            }
            pts[17] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
            pts[18].y() = std::numeric_limits<float>::infinity();
            if (outlier) pts[19] = {5000.0f, -4000.0f, 300.0f};
            const ndt::ScanCells cells = ndt::voxelise(cloud_of(pts), s, 6, 0.01);

            std::map<std::tuple<int, int, int>, std::vector<std::size_t>> groups;
            std::vector<VoxelKey> first_order;
            for (std::size_t i = 0; i < pts.size(); ++i) {
                if (!pts[i].allFinite()) {
                    EXPECT_EQ(cells.point_voxel[i], -1);
                    continue;
                }
                const VoxelKey k = voxel_key(pts[i], inv);
                auto& g = groups[{k.x, k.y, k.z}];
                if (g.empty()) first_order.push_back(k);
                g.push_back(i);
                ASSERT_GE(cells.point_voxel[i], 0);
                EXPECT_TRUE(cells.cells.keys()[cells.point_voxel[i]] == k) << i;
            }
            ASSERT_EQ(cells.cells.size(), groups.size());
            for (std::size_t v = 0; v < first_order.size(); ++v) {
                const VoxelKey& k = cells.cells.keys()[v];
                ASSERT_TRUE(k == first_order[v]) << "voxels are numbered by first point";
                const auto& g = groups.at({k.x, k.y, k.z});
                const NdtCell& c = cells.cells.cells()[v];
                ASSERT_EQ(c.count, g.size());
                Eigen::Matrix<long double, 3, 1> m = Eigen::Matrix<long double, 3, 1>::Zero();
                for (std::size_t i : g) m += pts[i].cast<long double>();
                m /= static_cast<long double>(g.size());
                const Eigen::Vector3d mean = m.cast<double>();
                EXPECT_LE((c.mean - mean).norm(), 1e-9 * std::max(mean.norm(), s)) << v;
                if (g.size() < 6) continue;
                Eigen::Matrix<long double, 3, 3> cv = Eigen::Matrix<long double, 3, 3>::Zero();
                for (std::size_t i : g) {
                    const Eigen::Matrix<long double, 3, 1> d = pts[i].cast<long double>() - m;
                    cv += d * d.transpose();
                }
                const Eigen::Matrix3d cov =
                    (cv / static_cast<long double>(g.size() - 1)).cast<double>();
                EXPECT_LE((c.covariance - cov).norm(), 1e-9 * cov.norm()) << v;
            }
        }
    }
}

TEST(NdtCells, OverlappedMapMatchesBruteForceOnEveryGrid) {
    const auto pts = random_points(6000, 1.0f, 4);
    const double s = 0.4;
    const ndt::NdtMap map = ndt::build_map(cloud_of(pts), s, 6, 0.01, true, 2);
    std::size_t expected = 0;
    for (int g = 0; g < 8; ++g) {
        const Eigen::Vector3d o(g & 1, (g >> 1) & 1, (g >> 2) & 1);
        for (const auto& [k, b] : brute_cells(pts, s, o * s / 2)) {
            if (b.n < 6) continue;
            ++expected;
            const auto [x, y, z] = k;
            const VoxelKey h{2 * x + 1 + static_cast<int>(o.x()),
                             2 * y + 1 + static_cast<int>(o.y()),
                             2 * z + 1 + static_cast<int>(o.z())};
            const NdtCell* c = map.cells.find(h);
            ASSERT_TRUE(c) << g;
            EXPECT_EQ(c->count, b.n);
            EXPECT_LT((c->mean - b.mean).norm(), 1e-5);
            EXPECT_LT((c->covariance - b.cov).norm(), 1e-5);
            // The cell's centre is h * s / 2: its mean lies within half a voxel of it.
            const Eigen::Vector3d centre = Eigen::Vector3d(h.x, h.y, h.z) * s / 2;
            EXPECT_LE((c->mean - centre).cwiseAbs().maxCoeff(), s / 2 + 1e-6);
        }
    }
    EXPECT_EQ(map.cells.size(), expected);
}

TEST(NdtClass, ClassifiesSyntheticShapes) {
    using S = ndt_class::Shape;
    const ndt_class::Config cfg;
    const Eigen::Vector3f axes[] = {{0, 0, 1}, {1, 0, 0}, {1, 1, 0.3f}};
    for (S shape : {S::Sphere, S::Sheet, S::Line})
        for (const auto& axis : axes) {
            const auto pts = shape_points(shape, axis, 11);
            const ndt::ScanCells sc = ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01);
            ASSERT_EQ(sc.cells.size(), 1u);
            const NdtCell& c = sc.cells.cells()[0];
            EXPECT_EQ(ndt_class::classify(c, 6, cfg), shape);
            // A sheet's normal is the eigenvector of the smallest eigenvalue, a line's direction
            // that of the largest.
            if (shape != S::Sphere) {
                const int col = shape == S::Sheet ? 0 : 2;
                EXPECT_GT(std::abs(c.eigenvectors.col(col).dot(axis.normalized().cast<double>())),
                          0.999);
            }
        }
    NdtCell few;
    few.count = 5;
    EXPECT_EQ(ndt_class::classify(few, 6, cfg), S::Empty);
}

TEST(NdtClass, SheetNormalsMatchWithinSixtyDegrees) {
    using S = ndt_class::Shape;
    ndt_class::Config cfg;      // Nt = 0.5: |cos| >= 0.5 matches
    cfg.sheet_thickness_m = 0;  // the paper's tests (the thickness and partial-view rules are
    cfg.sheet_tolerance_m = 0;  // tested below)
    const auto cell_of = [](const Eigen::Vector3f& n) {
        const auto pts = shape_points(S::Sheet, n, 5);
        return ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01).cells.cells()[0];
    };
    const NdtCell flat = cell_of({0, 0, 1});
    const float deg = static_cast<float>(M_PI / 180);
    const NdtCell tilt50 = cell_of({std::sin(50 * deg), 0, std::cos(50 * deg)});
    const NdtCell tilt70 = cell_of({std::sin(70 * deg), 0, std::cos(70 * deg)});
    EXPECT_EQ(ndt_class::dissimilarity(flat, S::Sheet, tilt50, S::Sheet, cfg), 0.0f);
    EXPECT_NEAR(ndt_class::dissimilarity(flat, S::Sheet, tilt70, S::Sheet, cfg),
                1 - std::cos(70 * deg), 0.01);
    EXPECT_EQ(ndt_class::dissimilarity(flat, S::Sheet, flat, S::Line, cfg), 1.0f);
}

TEST(NdtClass, PartialViewOfASheetMatchesIt) {
    // The map sees a whole floor (normal z); the scan sees only a strip of it (a line in the
    // floor's plane), a post standing on it (a vertical line), or a cube on it (a sphere).
    using S = ndt_class::Shape;
    ndt_class::Config cfg;
    const auto cell_of = [](const std::vector<Eigen::Vector3f>& pts) {
        return ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01).cells.cells()[0];
    };
    const NdtCell floor = cell_of(shape_points(S::Sheet, {0, 0, 1}, 5));
    const NdtCell strip = cell_of(shape_points(S::Line, {1, 1, 0}, 6));
    const NdtCell post = cell_of(shape_points(S::Line, {0, 0, 1}, 7));
    const NdtCell cube = cell_of(shape_points(S::Sphere, {0, 0, 1}, 8));
    // The spread along the normal is the noise of shape_points (2 mm) for the strip, the
    // uniform extent (0.3 / sqrt(12) = 8.7 cm) for the post and the cube.
    EXPECT_NEAR(ndt_class::spread_along(strip, floor.eigenvectors.col(0)), 0.002, 0.0005);
    EXPECT_NEAR(ndt_class::spread_along(post, floor.eigenvectors.col(0)), 0.3 / std::sqrt(12.0),
                0.01);
    EXPECT_EQ(ndt_class::dissimilarity(strip, S::Line, floor, S::Sheet, cfg), 0.0f);
    EXPECT_EQ(ndt_class::dissimilarity(post, S::Line, floor, S::Sheet, cfg), 1.0f);
    EXPECT_EQ(ndt_class::dissimilarity(cube, S::Sphere, floor, S::Sheet, cfg), 1.0f);
    // Only a map sheet is seen in part: a scan sheet on a map line is still a change.
    EXPECT_EQ(ndt_class::dissimilarity(floor, S::Sheet, strip, S::Line, cfg), 1.0f);
    cfg.sheet_tolerance_m = 0;  // the paper's test: classes must agree
    EXPECT_EQ(ndt_class::dissimilarity(strip, S::Line, floor, S::Sheet, cfg), 1.0f);
}

TEST(NdtClass, ThickSheetOnAThinMapSheetIsAChange) {
    // Floors with Gaussian noise along their normal z: the scan's 2.5 cm floor (still a sheet:
    // l1 / l2 = 0.025^2 / (0.3^2 / 12) = 0.083) holds something the map's 2 mm floor does not.
    // A thin sheet tilted by 50 degrees passes Nt but spreads 0.087 sin 50 = 6.6 cm along the
    // map's normal: changed. Tilted by 5 degrees (0.8 cm): matches.
    using S = ndt_class::Shape;
    const auto floor_cell = [](float sigma, std::uint32_t seed) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<float> u(-0.15f, 0.15f);
        std::normal_distribution<float> n(0.0f, sigma);
        std::vector<Eigen::Vector3f> pts(400);
        for (auto& p : pts) p = Eigen::Vector3f(0.2f + u(rng), 0.2f + u(rng), 0.2f + n(rng));
        return ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01).cells.cells()[0];
    };
    ndt_class::Config cfg;  // sheet_thickness_m 0.02
    const NdtCell thin = floor_cell(0.002f, 1), thick = floor_cell(0.025f, 2);
    const NdtCell thick_map = floor_cell(0.025f, 3);
    ASSERT_EQ(ndt_class::classify(thick, 6, cfg), S::Sheet);
    EXPECT_EQ(ndt_class::dissimilarity(thick, S::Sheet, thin, S::Sheet, cfg), 1.0f);
    EXPECT_EQ(ndt_class::dissimilarity(thin, S::Sheet, thin, S::Sheet, cfg), 0.0f);
    const auto tilted = [&](float deg) {
        const float r = deg * static_cast<float>(M_PI / 180);
        return ndt::voxelise(cloud_of(shape_points(S::Sheet, {std::sin(r), 0, std::cos(r)}, 9)),
                             0.4, 6, 0.01)
            .cells.cells()[0];
    };
    EXPECT_EQ(ndt_class::dissimilarity(tilted(50), S::Sheet, thin, S::Sheet, cfg), 1.0f);
    EXPECT_EQ(ndt_class::dissimilarity(tilted(5), S::Sheet, thin, S::Sheet, cfg), 0.0f);
    // Relative to the map's own thickness: a noisy map matches an equally noisy scan.
    EXPECT_EQ(ndt_class::dissimilarity(thick, S::Sheet, thick_map, S::Sheet, cfg), 0.0f);
    cfg.sheet_thickness_m = 0;  // the paper's test: the normals agree, so they match
    EXPECT_EQ(ndt_class::dissimilarity(thick, S::Sheet, thin, S::Sheet, cfg), 0.0f);
}

TEST(NdtClass, PartialViewOfASphereIsContainedInIt) {
    // The map voxel is a filled 0.3 m cube (a sphere: a step or clutter). A scan that sees one
    // slice of it (a sheet through its middle, a line along one edge direction) spreads no more
    // than the cube in any direction: contained, so it matches. A line along the cube's
    // diagonal, 0.3 sqrt(3) long, spreads 0.52 / sqrt(12) = 15 cm along it, the cube only
    // 8.7 cm: a change. So is the whole cube against a map cube half its size (4.3 cm).
    using S = ndt_class::Shape;
    const auto cell_of = [](const std::vector<Eigen::Vector3f>& pts) {
        return ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01).cells.cells()[0];
    };
    ndt_class::Config cfg;  // sheet_tolerance_m 0.02
    const NdtCell cube = cell_of(shape_points(S::Sphere, {0, 0, 1}, 11));
    const NdtCell slice = cell_of(shape_points(S::Sheet, {0, 0, 1}, 12));
    const NdtCell edge = cell_of(shape_points(S::Line, {1, 0, 0}, 13));
    std::vector<Eigen::Vector3f> diagonal = shape_points(S::Line, {1, 1, 1}, 14);
    for (auto& p : diagonal)
        p = Eigen::Vector3f(0.2f, 0.2f, 0.2f) +
            (p - Eigen::Vector3f(0.2f, 0.2f, 0.2f)) * std::sqrt(3.0f);
    const Eigen::Vector3f c(0.2f, 0.2f, 0.2f);
    std::vector<Eigen::Vector3f> small = shape_points(S::Sphere, {0, 0, 1}, 15);
    for (auto& p : small) p = c + 0.5f * (p - c);
    ASSERT_EQ(ndt_class::classify(cube, 6, cfg), S::Sphere);
    EXPECT_TRUE(ndt_class::contained_in(slice, cube, 0.02));
    EXPECT_EQ(ndt_class::dissimilarity(slice, S::Sheet, cube, S::Sphere, cfg), 0.0f);
    EXPECT_EQ(ndt_class::dissimilarity(edge, S::Line, cube, S::Sphere, cfg), 0.0f);
    EXPECT_FALSE(ndt_class::contained_in(cell_of(diagonal), cube, 0.02));
    EXPECT_EQ(ndt_class::dissimilarity(cell_of(diagonal), S::Line, cube, S::Sphere, cfg), 1.0f);
    EXPECT_FALSE(ndt_class::contained_in(cube, cell_of(small), 0.02));
    EXPECT_TRUE(ndt_class::contained_in(cell_of(small), cube, 0.02));
    cfg.sheet_tolerance_m = 0;  // the paper's test: classes must agree
    EXPECT_EQ(ndt_class::dissimilarity(slice, S::Sheet, cube, S::Sphere, cfg), 1.0f);
}

TEST(NdtClass, RangeNoiseAlongTheRayIsDiscounted) {
    // A floor strip (a line along x in the plane z = 0.2) whose points carry 3 cm of range noise
    // along a ray that meets the floor at 30 degrees (so 1.5 cm along the normal), on top of
    // 2 cm of real spread along z: the spread along the normal is hypot(2, 1.5) = 2.5 cm, above
    // the 2 cm tolerance. With the noise vector sigma d given, (sigma d . n)^2 = 1.5^2 is
    // discounted and the strip lies within the tolerance again (2.0 cm); the same vector across
    // the ray (sigma d . n = 0) changes nothing.
    using S = ndt_class::Shape;
    const Eigen::Vector3d d(std::cos(M_PI / 6), 0, -std::sin(M_PI / 6));  // 30 deg below x
    std::mt19937 rng(21);
    std::uniform_real_distribution<float> u(-0.15f, 0.15f);
    std::normal_distribution<float> along(0.0f, 0.03f), z(0.0f, 0.0199f);
    std::vector<Eigen::Vector3f> pts(4000);
    for (auto& p : pts)
        p = Eigen::Vector3f(0.2f + u(rng), 0.2f, 0.2f + z(rng)) + along(rng) * d.cast<float>();
    const NdtCell strip = ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01).cells.cells()[0];
    const NdtCell floor =
        ndt::voxelise(cloud_of(shape_points(S::Sheet, {0, 0, 1}, 5)), 0.4, 6, 0.01)
            .cells.cells()[0];
    const Eigen::Vector3d n = floor.eigenvectors.col(0);
    EXPECT_NEAR(ndt_class::spread_along(strip, n), std::hypot(0.02, 0.015), 0.002);
    EXPECT_NEAR(ndt_class::spread_along(strip, n, 0.03 * d), 0.02, 0.002);
    ndt_class::Config cfg;
    const S shape = ndt_class::classify(strip, 6, cfg);
    ASSERT_NE(shape, S::Sheet);
    EXPECT_EQ(ndt_class::dissimilarity(strip, shape, floor, S::Sheet, cfg), 1.0f);
    cfg.sheet_tolerance_m = 0.021;  // the 2.0 cm left, with a margin for the sampling
    EXPECT_EQ(ndt_class::dissimilarity(strip, shape, floor, S::Sheet, cfg, 0.03 * d), 0.0f);
    EXPECT_EQ(
        ndt_class::dissimilarity(strip, shape, floor, S::Sheet, cfg, Eigen::Vector3d(0, 0.03, 0)),
        1.0f);
}

TEST(NdtClass, OverlapMatchesASheetAcrossAVoxelFace) {
    // A floor at z = +0.05 in the map and at z = -0.05 in the scan (voxel 0.4 m: the face z = 0
    // lies between them). Without overlap the scan's sheet lies in voxel z = -1, where the map
    // has nothing: changed. With overlap the map voxel centred at z = 0 (h.z = 0, covering
    // [-0.2, 0.2)) holds the map's floor, one of the 27 around the scan voxel: unchanged.
    std::vector<Eigen::Vector3f> map_pts, scan_pts;
    for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j) {
            const float x = 0.01f + 0.019f * i, y = 0.01f + 0.019f * j;
            map_pts.push_back({x, y, 0.05f + 0.001f * ((i + j) % 3)});
            scan_pts.push_back({x + 0.005f, y, -0.05f + 0.001f * ((i * j) % 3)});
        }
    for (bool overlap : {false, true}) {
        ndt_class::Config cfg;
        cfg.overlap = overlap;
        const auto model = ndt_class::build(cloud_of(map_pts), cfg, {});
        ASSERT_TRUE(model.ok());
        const auto r = ndt_class::detect(*model, cloud_of(scan_pts), cfg, {});
        ASSERT_TRUE(r.ok());
        for (std::uint8_t c : r->scan_change) ASSERT_EQ(c, overlap ? 0 : 1);
    }
}

TEST(NdtClass, VotesFollowTheGaussianWeights) {
    // Voxel 0.4 m, sigma 0.2 m: w = exp(-|d|^2 0.16 / 0.08) = exp(-2 |d|^2).
    ndt_class::Config cfg;
    VoxelMap<float> votes(0.4);
    ndt_class::cast_votes(votes, {{0, 0, 0}}, cfg.vote_sigma_m);
    EXPECT_EQ(votes.size(), 27u);
    EXPECT_FLOAT_EQ(*votes.find({0, 0, 0}), 1.0f);
    EXPECT_FLOAT_EQ(*votes.find({1, 0, 0}), std::exp(-2.0f));
    EXPECT_FLOAT_EQ(*votes.find({0, -1, 1}), std::exp(-4.0f));
    EXPECT_FLOAT_EQ(*votes.find({-1, 1, 1}), std::exp(-6.0f));
    // Two neighbouring changed voxels in a second scan: (1,0,0) gets 1 + 2 exp(-2) in all.
    ndt_class::cast_votes(votes, {{0, 0, 0}, {1, 0, 0}}, cfg.vote_sigma_m);
    EXPECT_FLOAT_EQ(*votes.find({0, 0, 0}), 2.0f + std::exp(-2.0f));
    EXPECT_FLOAT_EQ(*votes.find({1, 0, 0}), 1.0f + 2 * std::exp(-2.0f));
    EXPECT_FLOAT_EQ(*votes.find({2, 0, 0}), std::exp(-2.0f));
}

TEST(NdtClass, VotingKeepsOnlyRepeatedChanges) {
    // A sheet in the map; scan 1 adds a box in voxel A, scan 2 adds it again and a one-off
    // line in voxel B. With threshold 2, A passes after scan 2 and B never does.
    std::vector<Eigen::Vector3f> floor;
    for (int i = 0; i < 60; ++i)
        for (int j = 0; j < 60; ++j) floor.push_back({0.02f * i, 0.02f * j, 0.01f});
    const auto box = shape_points(ndt_class::Shape::Sphere, {0, 0, 1}, 1);  // voxel (0,0,0)
    std::vector<Eigen::Vector3f> line;
    for (int i = 0; i < 30; ++i) line.push_back({0.85f, 0.85f, 0.45f + 0.01f * i});
    ndt_class::Config cfg;
    cfg.vote_threshold = 2;
    const auto model = ndt_class::build(cloud_of(floor), cfg, {});
    ASSERT_TRUE(model.ok());
    ndt_class::VoteGrid grid(cfg);
    std::vector<Eigen::Vector3f> s1 = floor, s2 = floor;
    for (const auto& p : box) s1.push_back(p + Eigen::Vector3f(0, 0, 0.2f));
    s2 = s1;
    s2.insert(s2.end(), line.begin(), line.end());
    std::vector<ChangeResult> results;
    for (const auto* s : {&s1, &s2}) {
        const auto ch = ndt_class::compare(*model, cloud_of(*s), cfg);
        ASSERT_TRUE(ch.ok());
        ndt_class::vote(grid, *model, *ch);
        results.push_back(ndt_class::to_result(*model, *ch, cfg, &grid));
    }
    EXPECT_EQ(results[0].scan_changed_count(), 0u);  // one vote each so far
    std::size_t box_flagged = 0, line_flagged = 0;
    for (std::size_t i = floor.size(); i < s2.size(); ++i)
        (i < s1.size() ? box_flagged : line_flagged) += results[1].scan_change[i];
    EXPECT_GT(box_flagged, box.size() / 2);
    EXPECT_EQ(line_flagged, 0u);
}

// Points 1.4 m apart (as the Autzen survey) leave every 0.4 m voxel below min_points: the
// reference side is still reported, wholly unobserved and unchanged, and the build says why.
TEST(NdtClass, TooSparseAReferenceIsReportedAsUnobserved) {
    std::vector<Eigen::Vector3f> sparse;
    for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j) sparse.emplace_back(1.4f * i, 1.4f * j, 0.0f);
    ndt_class::Config cfg;
    ASSERT_TRUE(cfg.removed);
    std::vector<std::string> notes;
    RunContext ctx;
    ctx.log = [&](std::string_view line) { notes.emplace_back(line); };
    const auto model = ndt_class::build(cloud_of(sparse), cfg, ctx);
    ASSERT_TRUE(model.ok());
    ASSERT_EQ(notes.size(), 1u);
    EXPECT_NE(notes[0].find("nothing can be judged"), std::string::npos);
    const auto r = ndt_class::detect(*model, cloud_of(sparse), cfg, ctx);
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->reference_change.size(), sparse.size());
    for (std::size_t i = 0; i < sparse.size(); ++i) {
        EXPECT_EQ(r->reference_change[i], 0);
        EXPECT_EQ(r->reference_observed[i], 0);
    }
    EXPECT_EQ(r->scan_changed_count(), 0u);
}

TEST(NdtSdp, MatchesBruteForceMahalanobis) {
    const auto ref = random_points(5000, 1.0f, 8);
    const auto queries = random_points(500, 1.3f, 9);
    const ndt::NdtMap map = ndt::build_map(cloud_of(ref), 0.3, 6, 0.01, false, 1);
    const std::vector<float> p = ndt_sdp::difference_probability(map.cells, queries, 6, false, 1);
    const std::vector<float> q = ndt_sdp::difference_probability(map.cells, queries, 6, true, 1);
    for (std::size_t i = 0; i < queries.size(); ++i) {
        const Eigen::Vector3d x = queries[i].cast<double>();
        const VoxelKey k = voxel_key(queries[i], static_cast<float>(1 / 0.3));
        double best = std::numeric_limits<double>::infinity();
        for (std::size_t c = 0; c < map.cells.size(); ++c) {
            const VoxelKey d{map.cells.keys()[c].x - k.x, map.cells.keys()[c].y - k.y,
                             map.cells.keys()[c].z - k.z};
            if (std::abs(d.x) > 1 || std::abs(d.y) > 1 || std::abs(d.z) > 1) continue;
            const NdtCell& cell = map.cells.cells()[c];
            best = std::min(best, (x - cell.mean).dot(cell.inverse * (x - cell.mean)));
        }
        EXPECT_NEAR(p[i], 1 - std::exp(-best / 2), 1e-4) << i;
        EXPECT_NEAR(q[i], ndt_sdp::chi_square3_cdf(best), 1e-4) << i;
    }
}

TEST(NdtSdp, ChiSquareCdfKnownQuantiles) {
    // Tabulated chi-square quantiles, 3 degrees of freedom.
    EXPECT_NEAR(ndt_sdp::chi_square3_cdf(6.251389), 0.90, 1e-6);
    EXPECT_NEAR(ndt_sdp::chi_square3_cdf(7.814728), 0.95, 1e-6);
    EXPECT_NEAR(ndt_sdp::chi_square3_cdf(11.344867), 0.99, 1e-6);
    EXPECT_NEAR(ndt_sdp::chi_square3_cdf(2 * std::log(10.0)), 1 - 0.2035, 1e-3);  // the paper's
    EXPECT_EQ(ndt_sdp::chi_square3_cdf(0), 0.0);
    EXPECT_EQ(ndt_sdp::chi_square3_cdf(std::numeric_limits<double>::infinity()), 1.0);
}

TEST(NdtL2, ClosedFormForShiftedEqualShapes) {
    const auto pts = shape_points(ndt_class::Shape::Sphere, {0, 0, 1}, 2);
    const NdtCell a = ndt::voxelise(cloud_of(pts), 0.4, 6, 0.01).cells.cells()[0];
    EXPECT_NEAR(ndt_l2::l2_distance(a, a), 0.0, 1e-9);
    NdtCell b = a;
    b.mean += Eigen::Vector3d(0.05, -0.02, 0.01);
    const Eigen::Vector3d d = b.mean - a.mean;
    // Equal covariances S: D = 1 - exp(-d^T S^-1 d / 4).
    EXPECT_NEAR(ndt_l2::l2_distance(a, b), 1 - std::exp(-d.dot(a.inverse * d) / 4), 1e-9);
    EXPECT_NEAR(ndt_l2::l2_distance(a, b), ndt_l2::l2_distance(b, a), 1e-12);
}

TEST(NdtModel, FileRoundTripAndErrors) {
    const auto pts = random_points(3000, 1.0f, 12);
    PointCloud reference = cloud_of(pts);
    reference.origin = {5e5, 4e6, 12.5};  // UTM-size: scans must be put relative to it
    const ndt::NdtMap map = ndt::build_map(reference, 0.4, 6, 0.01, true, 1);
    const auto dir = std::filesystem::temp_directory_path() / "mapdiff_test_ndt";
    std::filesystem::create_directories(dir);
    const auto path = dir / "model.ndt";
    ASSERT_TRUE(ndt::save_model(path, map).ok());
    const auto loaded = ndt::load_model(path);
    ASSERT_TRUE(loaded.ok()) << loaded.error().message;
    EXPECT_EQ(loaded->voxel_size_m, map.voxel_size_m);
    EXPECT_EQ(loaded->overlapped, map.overlapped);
    EXPECT_EQ(loaded->origin, reference.origin);
    EXPECT_EQ(loaded->point_voxel, map.point_voxel);
    ASSERT_EQ(loaded->cells.size(), map.cells.size());
    for (std::size_t c = 0; c < map.cells.size(); ++c) {
        ASSERT_TRUE(loaded->cells.keys()[c] == map.cells.keys()[c]);
        const NdtCell &x = loaded->cells.cells()[c], &y = map.cells.cells()[c];
        EXPECT_EQ(x.count, y.count);
        EXPECT_EQ(x.mean, y.mean);
        EXPECT_EQ(x.covariance, y.covariance);
        EXPECT_LT((x.inverse - y.inverse).norm(), 1e-9 * (1 + y.inverse.norm()));
    }
    const auto missing = ndt::load_model(dir / "absent.ndt");
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("absent.ndt"), std::string::npos);
    const std::string bytes = ndt::serialize(map);
    for (std::size_t cut : {std::size_t{3}, std::size_t{20}, bytes.size() / 2, bytes.size() - 1}) {
        const auto bad = ndt::deserialize(std::string_view(bytes).substr(0, cut), "cut.ndt");
        ASSERT_FALSE(bad.ok()) << cut;
        EXPECT_NE(bad.error().message.find("cut.ndt"), std::string::npos);
    }
    std::filesystem::remove_all(dir);
}

// The demo room (exact truth): a 0.4 m box added, a 0.6 x 0.6 x 0.5 m crate removed, everything
// else resampled with fresh 5 mm noise. Each method must flag most of the added box's points
// (its surfaces lie where the reference has only floor or air) and most of the crate's points,
// and almost nothing farther than two voxels from either object, where both epochs sample the
// same surfaces. The bounds are generous (half the object, 2 % of the far points) because they
// are derived from the geometry, not fitted to one seed; three seeds are checked.
class NdtDemo : public ::testing::TestWithParam<std::string> {};

TEST_P(NdtDemo, FindsTheAddedAndRemovedObjects) {
    for (std::uint32_t seed : {1u, 2u, 3u}) {
        sim::DemoSceneConfig sc;
        sc.seed = seed;
        const sim::DemoScene scene = sim::make_demo_scene(sc);
        auto detector = make_detector(GetParam(), {});
        ASSERT_TRUE(detector.ok()) << detector.error().message;
        const auto r = detect_change(**detector, scene.reference, scene.scan,
                                     Eigen::Isometry3d::Identity(), {});
        ASSERT_TRUE(r.ok()) << r.error().message;
        const double margin = GetParam() == "ndt-sdp" ? 0.4 : 0.9;  // two of its voxels
        const auto near_change = [&](const Eigen::Vector3f& p) {
            for (const auto& o : scene.objects) {
                if (o.change == sim::DemoObject::Change::None) continue;
                const Eigen::Vector3f lo = o.box_min.array() - margin,
                                      hi = o.box_max.array() + margin;
                if ((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all()) return true;
            }
            return false;
        };
        std::size_t added = 0, added_hit = 0, far = 0, far_hit = 0;
        for (std::size_t i = 0; i < scene.scan.size(); ++i) {
            if (scene.scan_truth[i]) {
                ++added;
                added_hit += r->scan_change[i];
            } else if (!near_change(scene.scan.points[i])) {
                ++far;
                far_hit += r->scan_change[i];
            }
        }
        std::size_t removed = 0, removed_hit = 0, rfar = 0, rfar_hit = 0;
        for (std::size_t i = 0; i < scene.reference.size(); ++i) {
            if (scene.reference_truth[i]) {
                ++removed;
                removed_hit += r->reference_change[i];
            } else if (!near_change(scene.reference.points[i])) {
                ++rfar;
                rfar_hit += r->reference_change[i];
            }
        }
        std::printf("%s seed %u: added %zu/%zu removed %zu/%zu far %zu/%zu rfar %zu/%zu\n",
                    GetParam().c_str(), seed, added_hit, added, removed_hit, removed, far_hit, far,
                    rfar_hit, rfar);
        EXPECT_GT(added_hit, added / 2) << GetParam() << " seed " << seed;
        if (GetParam() == "ndt-sdp") {
            // Defaults: 0.2 m cells (24 points on a plane cell at 600 points/m2) and
            // F_chi2_3(d2) > 0.99, which flags 1 % of a cell's own points, so the far bound is
            // the others' 2 %. The crate's cells are observed only within one 0.2 m voxel of
            // scan points: its sides' lowest 0.4 m, 0.96 of its 1.56 m2 (0.62), less the cells
            // the floor's scan Gaussians still explain: more than a third.
            EXPECT_GT(removed_hit, removed / 3) << seed;
            EXPECT_LT(far_hit, far / 50) << seed;
            EXPECT_LT(rfar_hit, rfar / 50) << seed;
            continue;
        }
        EXPECT_GT(removed_hit, removed / 2) << GetParam() << " seed " << seed;
        EXPECT_LT(far_hit, far / 50) << GetParam() << " seed " << seed;
        EXPECT_LT(rfar_hit, rfar / 50) << GetParam() << " seed " << seed;
    }
}

INSTANTIATE_TEST_SUITE_P(Methods,
                         NdtDemo,
                         ::testing::Values("ndt-sdp", "ndt-l2", "ndt-class"),
                         [](const auto& info) {
                             std::string n = info.param;
                             for (char& ch : n)
                                 if (ch == '-') ch = '_';
                             return n;
                         });

// The three methods' outputs on the demo room (points in random order, so nearly every point
// starts a new voxel): per-point flags bit for bit (FNV-1a hashes of the new-side, gone-side and
// observed flags) and the scores' sums, recorded with the hash-probe voxelisation of commit
// 9da693a, before ndt::voxelise grouped points first. The grouping keeps each voxel's numbering
// and point order, so the flags must not move; the moments now subtract the anchor in double
// (exact) where the old code rounded the difference to float (up to 7e-8 relative in a
// covariance), which moves scores in their last float bits only, hence the tolerance on sums.
// Re-record only for an intended change of a method's output. ndt-class re-recorded for its
// containment rule (partial views of map spheres and lines): scan side 945 -> 719 and 813 -> 725
// changed points, the reference side unchanged (that rule does not apply there).
namespace {

std::uint64_t fnv1a(const void* data, std::size_t bytes, std::uint64_t h = 1469598103934665603ull) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < bytes; ++i) h = (h ^ p[i]) * 1099511628211ull;
    return h;
}

struct OutputDigest {
    std::size_t scan_changed = 0, reference_changed = 0;
    std::uint64_t flags = 0;
    double scan_score_sum = 0, reference_score_sum = 0;  // over finite scores
};

OutputDigest digest(const ChangeResult& r) {
    OutputDigest d;
    for (auto f : r.scan_change) d.scan_changed += f;
    for (auto f : r.reference_change) d.reference_changed += f;
    std::uint64_t h = fnv1a(r.scan_change.data(), r.scan_change.size());
    h = fnv1a(r.reference_change.data(), r.reference_change.size(), h);
    d.flags = fnv1a(r.reference_observed.data(), r.reference_observed.size(), h);
    for (float v : r.scan_score) d.scan_score_sum += std::isfinite(v) ? v : 0.0;
    for (float v : r.reference_score) d.reference_score_sum += std::isfinite(v) ? v : 0.0;
    return d;
}

}  // namespace

TEST(NdtCells, MethodOutputsUnchangedByTheVoxelisation) {
    struct Expect {
        const char* method;
        std::uint32_t seed;
        OutputDigest d;
    };
    const Expect expected[] = {
        {"ndt-class", 1, {719, 1032, 0x0360ccc679429c59ull, 719, 1032}},
        {"ndt-class", 2, {725, 956, 0x8dce3fbc8f5015bdull, 725, 956}},
        {"ndt-sdp", 1, {602, 675, 0x44a3b10076080f26ull, 38551.980736471713, 7837.2233472317457}},
        {"ndt-sdp", 2, {599, 683, 0x988cfb9631212db2ull, 38791.904173344374, 7879.9512843824923}},
        {"ndt-l2", 1, {1145, 1391, 0x893b416b4f7800f8ull, 4076.0760831760708, 4367.8755866936408}},
        {"ndt-l2", 2, {1090, 1454, 0x82404c0a6a31f8faull, 3993.3139537987299, 4357.7577443104237}},
    };
    for (const Expect& e : expected) {
        sim::DemoSceneConfig sc;
        sc.seed = e.seed;
        const sim::DemoScene scene = sim::make_demo_scene(sc);
        auto detector = make_detector(e.method, {});
        ASSERT_TRUE(detector.ok()) << detector.error().message;
        const auto r = detect_change(**detector, scene.reference, scene.scan,
                                     Eigen::Isometry3d::Identity(), {});
        ASSERT_TRUE(r.ok()) << r.error().message;
        const OutputDigest d = digest(*r);
        const std::string what = std::string(e.method) + " seed " + std::to_string(e.seed);
        EXPECT_EQ(d.scan_changed, e.d.scan_changed) << what;
        EXPECT_EQ(d.reference_changed, e.d.reference_changed) << what;
        EXPECT_EQ(d.flags, e.d.flags) << what;
        EXPECT_NEAR(d.scan_score_sum, e.d.scan_score_sum, 1e-6 * (1 + e.d.scan_score_sum)) << what;
        EXPECT_NEAR(d.reference_score_sum, e.d.reference_score_sum,
                    1e-6 * (1 + e.d.reference_score_sum))
            << what;
    }
}
