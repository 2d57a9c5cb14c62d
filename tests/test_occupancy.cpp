// occupancy: the OctoMap reader and our map against OctoMap itself (the real fr079 map, and
// insertPointCloud on the same scans), the voxel traversal against dense sampling, the distance
// of equation 1 and Algorithm 2 in closed form, visibility on hand-built maps, the whole method
// on a hand-built scene, and ground removal against the real ISPRS ground labels.

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>
#include <random>
#include <set>
#include <tuple>

#include "mapdiff/core/veil.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/octomap_io.hpp"
#include "mapdiff/methods/ground.hpp"
#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_distance.hpp"
#include "mapdiff/methods/occupancy_features.hpp"
#include "mapdiff/methods/occupancy_map.hpp"
#include "mapdiff/methods/occupancy_visibility.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;
using namespace mapdiff::occupancy;
namespace fs = std::filesystem;

namespace {

const fs::path kRoot = MAPDIFF_REAL_DATA;

#define SKIP_WITHOUT_REAL_DATA()  \
    if (!fs::is_directory(kRoot)) \
    GTEST_SKIP() << "real data folder " << kRoot.string() << " is absent; skipping"

using Key3 = std::tuple<int, int, int>;
Key3 tup(const VoxelKey& k) {
    return {k.x, k.y, k.z};
}

// Points on the inside of an axis-aligned room [lo, hi] and on one box inside, as a sensor at
// `origin` sees them: each ray's first hit (analytic), with a little range noise.
std::vector<Eigen::Vector3f> scan_room(const Eigen::Vector3f& origin,
                                       const Eigen::Vector3f& lo,
                                       const Eigen::Vector3f& hi,
                                       const Eigen::Vector3f& box_lo,
                                       const Eigen::Vector3f& box_hi,
                                       int rays,
                                       std::uint32_t seed,
                                       float noise = 0.005f) {
    std::mt19937 rng(seed);
    std::normal_distribution<float> gauss(0.0f, 1.0f);
    std::uniform_real_distribution<float> uni(-1.0f, 1.0f);
    std::vector<Eigen::Vector3f> out;
    for (int i = 0; i < rays; ++i) {
        Eigen::Vector3f d(uni(rng), uni(rng), 0.6f * uni(rng));
        if (d.norm() < 1e-3f) continue;
        d.normalize();
        // Exit of the room (slab method from inside).
        float t = std::numeric_limits<float>::infinity();
        for (int a = 0; a < 3; ++a) {
            if (d[a] > 0) t = std::min(t, (hi[a] - origin[a]) / d[a]);
            if (d[a] < 0) t = std::min(t, (lo[a] - origin[a]) / d[a]);
        }
        // Entry of the box, if it comes first.
        float t0 = 0, t1 = t;
        bool box = true;
        for (int a = 0; a < 3 && box; ++a) {
            if (std::abs(d[a]) < 1e-9f) {
                box = origin[a] >= box_lo[a] && origin[a] <= box_hi[a];
                continue;
            }
            float ta = (box_lo[a] - origin[a]) / d[a], tb = (box_hi[a] - origin[a]) / d[a];
            if (ta > tb) std::swap(ta, tb);
            t0 = std::max(t0, ta);
            t1 = std::min(t1, tb);
            box = t0 <= t1;
        }
        if (box && box_hi.x() > box_lo.x() && t0 > 0) t = t0;
        out.push_back(origin + d * (t + noise * gauss(rng)));
    }
    return out;
}

// A cloud of `points` scanned from `origin` (its sensor pose).
PointCloud posed(std::vector<Eigen::Vector3f> points, const Eigen::Vector3f& origin) {
    PointCloud c;
    c.points = std::move(points);
    c.width = static_cast<std::uint32_t>(c.size());
    c.sensor_pose = Eigen::Isometry3d(Eigen::Translation3d(origin.cast<double>()));
    return c;
}

// The same blocks in the same order, every log-odds equal (both NaN: unobserved).
void expect_same_map(const OccupancyMap& got, const OccupancyMap& expected) {
    ASSERT_EQ(got.block_keys().size(), expected.block_keys().size());
    for (std::size_t i = 0; i < got.blocks().size(); ++i) {
        ASSERT_TRUE(got.block_keys()[i] == expected.block_keys()[i]);
        for (int j = 0; j < OccupancyMap::kBlockVoxels; ++j) {
            const float x = got.blocks()[i].log_odds[j], y = expected.blocks()[i].log_odds[j];
            ASSERT_TRUE((std::isnan(x) && std::isnan(y)) || x == y);
        }
    }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Reference map from an OctoMap file.

TEST(OccupancyOctomap, RealFr079LoadsAsOctomapSeesIt) {
    SKIP_WITHOUT_REAL_DATA();
    const fs::path path = kRoot / "octomap-fr079/geb079.bt";
    octomap::OcTree tree(0.1);
    ASSERT_TRUE(tree.readBinary(path.string()));
    std::size_t leaves = 0, occupied = 0;
    for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it) {
        ++leaves;
        occupied += tree.isNodeOccupied(*it);
    }
    EXPECT_EQ(occupied, 143729u);  // the data README's count

    auto cloud = io::read_octomap(path, true);
    ASSERT_TRUE(cloud.ok()) << cloud.error().message;
    EXPECT_EQ(cloud->size(), leaves);
    EXPECT_EQ(*cloud->meta("octomap.resolution"), "0.08");
    const auto occ = cloud->field("occupied")->as<std::uint8_t>();
    EXPECT_EQ(static_cast<std::size_t>(std::count(occ.begin(), occ.end(), 1)), occupied);
    auto only = io::read_cloud(path);  // the generic reader: occupied leaves only
    ASSERT_TRUE(only.ok()) << only.error().message;
    EXPECT_EQ(only->size(), occupied);

    auto map = map_from_octomap_cloud(*cloud);
    ASSERT_TRUE(map.ok()) << map.error().message;
    EXPECT_DOUBLE_EQ(map->resolution_m(), 0.08);
    // Pruned leaves expanded: occupied finest voxels = OctoMap's occupied volume / res^3.
    double occupied_volume = 0;
    for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it)
        if (tree.isNodeOccupied(*it)) occupied_volume += std::pow(it.getSize() / 0.08, 3);
    EXPECT_EQ(map->occupied_keys().size(), static_cast<std::size_t>(std::lround(occupied_volume)));
    // Every probe agrees with OctoMap's own search: known or not, occupied or not.
    double mx, my, mz, Mx, My, Mz;
    tree.getMetricMin(mx, my, mz);
    tree.getMetricMax(Mx, My, Mz);
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> ux(mx, Mx), uy(my, My), uz(mz, Mz);
    int known = 0;
    for (int i = 0; i < 200000; ++i) {
        const Eigen::Vector3f p(static_cast<float>(ux(rng)), static_cast<float>(uy(rng)),
                                static_cast<float>(uz(rng)));
        const octomap::OcTreeNode* node = tree.search(p.x(), p.y(), p.z());
        const VoxelKey k = map->key_of(p);
        ASSERT_EQ(map->observed(k), node != nullptr) << p.transpose();
        if (node) {
            ++known;
            ASSERT_EQ(map->occupied(k), tree.isNodeOccupied(node)) << p.transpose();
        }
    }
    EXPECT_GT(known, 10000);
}

TEST(OccupancyOctomap, BadFilesGiveOneErrorNamingTheFile) {
    const fs::path dir = fs::temp_directory_path() / "mapdiff_occ_bad";
    fs::create_directories(dir);
    const fs::path bad = dir / "bad.bt";
    { std::ofstream(bad) << "not an octomap\n"; }
    auto r = io::read_octomap(bad, true);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find(bad.string()), std::string::npos);
    const fs::path trunc = dir / "trunc.bt";
    { std::ofstream(trunc) << "# Octomap OcTree binary file\nid OcTree\nsize 10\nres 0.1\ndata\n"; }
    auto t = io::read_octomap(trunc, true);
    ASSERT_FALSE(t.ok());
    EXPECT_NE(t.error().message.find(trunc.string()), std::string::npos);
    EXPECT_FALSE(io::read_octomap(dir / "missing.bt", true).ok());
}

// ---------------------------------------------------------------------------------------------
// Reference map built by ray casting, against OctoMap's insertPointCloud on the same scans.

TEST(OccupancyMap, InsertScanMatchesOctomap) {
    const Eigen::Vector3f lo(-4, -3, -0.5f), hi(5, 4, 2.5f), blo(1, 1, -0.5f),
        bhi(1.6f, 1.8f, 0.7f);
    const std::vector<Eigen::Vector3f> origins{
        {0.11f, 0.07f, 0.93f}, {2.73f, -1.4f, 1.21f}, {-2.2f, 2.3f, 0.4f}};
    const double res = 0.075;
    OccupancyMap ours(res);
    octomap::OcTree theirs(res);
    for (std::size_t s = 0; s < origins.size(); ++s) {
        const auto pts = scan_room(origins[s], lo, hi, blo, bhi, 20000, 10 + s);
        ours.insert_scan(pts, origins[s], 0.0, 2);
        octomap::Pointcloud pc;
        for (const auto& p : pts) pc.push_back(p.x(), p.y(), p.z());
        theirs.insertPointCloud(
            pc, octomap::point3d(origins[s].x(), origins[s].y(), origins[s].z()), -1, false, false);
    }
    // Compare every voxel either map knows.
    std::set<Key3> known;
    for (auto it = theirs.begin_leafs(); it != theirs.end_leafs(); ++it) {
        // A pruned leaf (eight equal children) stands for its finest voxels.
        const int side = 1 << (16 - it.getDepth());
        const octomap::OcTreeKey k = it.getIndexKey();
        for (int z = 0; z < side; ++z)
            for (int y = 0; y < side; ++y)
                for (int x = 0; x < side; ++x)
                    known.insert(
                        {int(k[0]) - 32768 + x, int(k[1]) - 32768 + y, int(k[2]) - 32768 + z});
    }
    std::size_t ours_known = ours.observed_count();
    std::size_t state_mismatch = 0, value_mismatch = 0, occupied = 0, unknown_in_ours = 0;
    for (const Key3& t : known) {
        const VoxelKey k{std::get<0>(t), std::get<1>(t), std::get<2>(t)};
        const octomap::OcTreeKey ok(static_cast<std::uint16_t>(k.x + 32768),
                                    static_cast<std::uint16_t>(k.y + 32768),
                                    static_cast<std::uint16_t>(k.z + 32768));
        const octomap::OcTreeNode* node = theirs.search(ok);
        ASSERT_NE(node, nullptr);
        if (!ours.observed(k)) {
            ++unknown_in_ours;
            continue;
        }
        occupied += theirs.isNodeOccupied(node);
        state_mismatch += ours.occupied(k) != theirs.isNodeOccupied(node);
        value_mismatch += std::abs(ours.log_odds(k) - node->getLogOdds()) > 1e-4f;
    }
    EXPECT_GT(occupied, 5000u);
    // Rays that pass exactly through voxel edges may be walked differently in float and double;
    // that touches a few voxels in a million.
    EXPECT_LE(unknown_in_ours, known.size() / 2000);
    EXPECT_LE(ours_known, known.size() + known.size() / 2000);
    EXPECT_LE(state_mismatch, known.size() / 2000) << "of " << known.size();
    // Log-odds: a voxel one implementation's ray grazed at an edge and the other's did not has
    // one miss more or less.
    EXPECT_LE(value_mismatch, known.size() / 10000) << "of " << known.size();
    std::printf(
        "ours vs OctoMap: %zu voxels known; %zu unknown to us, %zu more known by us, %zu "
        "occupied differently, %zu other log-odds\n",
        known.size(), unknown_in_ours, ours_known - (known.size() - unknown_in_ours),
        state_mismatch, value_mismatch);
}

// A reference of several scans, each cast from its own sensor: the same map as inserting them
// one by one (checked against OctoMap above), through the library and the registry.
// Each reference scan is cast from its own sensor; with the veil filter on (the default) its mixed
// pixels are left out first, as veiled_points finds them.
TEST(OccupancyMap, BuildFromScansCastsEachFromItsSensor) {
    const std::vector<Eigen::Vector3f> origins{{0.11f, 0.07f, 0.93f}, {2.73f, -1.4f, 1.21f}};
    OccupancyMap plain(0.075), filtered(0.075);
    std::vector<PointCloud> scans;
    std::size_t left_out = 0;
    for (std::size_t s = 0; s < origins.size(); ++s) {
        PointCloud c;
        c.points = scan_room(origins[s], {-4, -3, -0.5f}, {5, 4, 2.5f}, {1, 1, -0.5f},
                             {1.6f, 1.8f, 0.7f}, 20000, 20 + s);
        c.width = static_cast<std::uint32_t>(c.points.size());
        c.sensor_pose = Eigen::Isometry3d(Eigen::Translation3d(origins[s].cast<double>()));
        plain.insert_scan(c.points, origins[s], 0.0, 1);
        std::vector<Eigen::Vector3f> kept = c.points;
        const auto veiled = veiled_points(c.points, std::vector<std::uint8_t>(kept.size(), 1),
                                          origins[s], VeilConfig{}, 1);
        for (std::size_t i = 0; i < kept.size(); ++i)
            if (veiled[i]) kept[i] = Eigen::Vector3f::Constant(NAN), ++left_out;
        filtered.insert_scan(kept, origins[s], 0.0, 1);
        scans.push_back(std::move(c));
    }
    EXPECT_GT(left_out, 0u);  // the room's box edges seen at grazing angles
    occupancy::Config off;
    off.veil_filter = false;
    const auto built_plain = occupancy::build_scans(scans, off, {});
    ASSERT_TRUE(built_plain.ok()) << built_plain.error().message;
    expect_same_map(built_plain->map, plain);
    const auto built = occupancy::build_scans(scans, occupancy::Config{}, {});
    ASSERT_TRUE(built.ok()) << built.error().message;
    expect_same_map(built->map, filtered);
    auto detector = make_detector("occupancy", {});
    ASSERT_TRUE(detector.ok());
    EXPECT_TRUE((*detector)->builds_from_scans());
    EXPECT_TRUE((*detector)->build_from_scans(scans, {}).ok());
    scans[1].sensor_pose.reset();
    const auto bad = (*detector)->build_from_scans(scans, {});
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("reference scan 1 has no sensor pose"), std::string::npos);
    auto c2c = make_detector("c2c", {});
    ASSERT_TRUE(c2c.ok());
    EXPECT_FALSE((*c2c)->builds_from_scans());
    EXPECT_FALSE((*c2c)->build_from_scans(scans, {}).ok());
}

TEST(OccupancyMap, ThreadCountDoesNotChangeTheMap) {
    const Eigen::Vector3f o(0.1f, 0.2f, 1.0f);
    const auto pts =
        scan_room(o, {-4, -3, -0.5f}, {5, 4, 2.5f}, {1, 1, -0.5f}, {1.6f, 1.8f, 0.7f}, 20000, 3);
    OccupancyMap a(0.075), b(0.075);
    a.insert_scan(pts, o, 0.0, 1);
    b.insert_scan(pts, o, 0.0, 4);
    expect_same_map(a, b);
}

// ---------------------------------------------------------------------------------------------
// Voxel traversal against dense sampling of the segment.

TEST(VoxelTraversal, MatchesDenseSamplingOnRandomSegments) {
    std::mt19937 rng(7);
    std::uniform_real_distribution<float> u(-3.0f, 3.0f);
    const float res = 0.075f, inv = 1.0f / res;
    for (int trial = 0; trial < 2000; ++trial) {
        const Eigen::Vector3f a(u(rng), u(rng), u(rng));
        Eigen::Vector3f b(u(rng), u(rng), u(rng));
        if (trial % 10 == 0) b.z() = a.z();  // axis-parallel and planar cases
        if (trial % 20 == 0) b.y() = a.y();
        std::vector<VoxelKey> walked;
        traverse_segment(a, b, inv, [&](const VoxelKey& k) {
            walked.push_back(k);
            return true;
        });
        // Ends where the segment ends; consecutive voxels are face neighbours; no repeats.
        ASSERT_TRUE(walked.front() == voxel_key(a, inv));
        ASSERT_TRUE(walked.back() == voxel_key(b, inv));
        std::set<Key3> seen;
        for (std::size_t i = 0; i < walked.size(); ++i) {
            ASSERT_TRUE(seen.insert(tup(walked[i])).second);
            if (i) {
                const VoxelKey d{walked[i].x - walked[i - 1].x, walked[i].y - walked[i - 1].y,
                                 walked[i].z - walked[i - 1].z};
                ASSERT_EQ(std::abs(d.x) + std::abs(d.y) + std::abs(d.z), 1);
            }
        }
        // Every voxel a dense sample lands in is walked, except within rounding of a voxel edge.
        const int samples = 20000;
        for (int s = 0; s <= samples; ++s) {
            const float t = static_cast<float>(s) / samples;
            const Eigen::Vector3f p = a + t * (b - a);
            const VoxelKey k = voxel_key(p, inv);
            if (seen.count(tup(k))) continue;
            // Only allowed when p is within 1e-4 voxels of a boundary.
            const Eigen::Vector3f f = p * inv;
            float edge = 1.0f;
            for (int i = 0; i < 3; ++i) edge = std::min(edge, std::abs(f[i] - std::round(f[i])));
            ASSERT_LT(edge, 1e-4f) << "trial " << trial << " sample " << s;
        }
        // And the walk is no longer than the number of boundaries crossed plus one.
        const VoxelKey ka = voxel_key(a, inv), kb = voxel_key(b, inv);
        ASSERT_EQ(walked.size(),
                  static_cast<std::size_t>(std::abs(kb.x - ka.x) + std::abs(kb.y - ka.y) +
                                           std::abs(kb.z - ka.z) + 1));
    }
}

namespace {

// The same walk with its boundary crossings' t in double (t_first + m t_delta): the voxels of
// the exact segment but at ties within double rounding.
std::vector<VoxelKey> double_walk(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float inv) {
    const Eigen::Vector3f pa = a * inv, pb = b * inv;  // as SegmentWalk scales them
    std::int32_t key[3], step[3], left[3], taken[3] = {0, 0, 0};
    double t_first[3], t_delta[3], t_max[3];
    constexpr double kInf = std::numeric_limits<double>::infinity();
    for (int i = 0; i < 3; ++i) {
        key[i] = floor_to_int(pa[i]);
        const std::int32_t end = floor_to_int(pb[i]);
        const double d = double(pb[i]) - double(pa[i]);
        left[i] = std::abs(end - key[i]);
        step[i] = end > key[i] ? 1 : -1;
        t_first[i] = t_delta[i] = t_max[i] = kInf;
        if (left[i] == 0 || d == 0) continue;
        t_first[i] = t_max[i] = (double(key[i] + (step[i] > 0 ? 1 : 0)) - double(pa[i])) / d;
        t_delta[i] = double(step[i]) / d;
    }
    std::vector<VoxelKey> out{{key[0], key[1], key[2]}};
    for (std::int32_t n = left[0] + left[1] + left[2]; n > 0; --n) {
        const int i =
            t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
        key[i] += step[i];
        ++taken[i];
        t_max[i] = --left[i] > 0 ? t_first[i] + taken[i] * t_delta[i] : kInf;
        out.push_back({key[0], key[1], key[2]});
    }
    return out;
}

}  // namespace

// The float walk's crossings come from a closed form (voxel_traversal.hpp), one or two roundings
// each, so over long segments it takes the double walk's voxels nearly always; summing t_delta
// crossing by crossing (Amanatides & Woo's running sum) drifts, and took other voxels at near
// ties on 63 % of these segments (against 2.7 % for the closed form, 20,000 segments).
TEST(VoxelTraversal, LongSegmentsTakeTheDoubleWalksVoxels) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> u(-100.0f, 100.0f);
    const float inv = 1.0f / 0.075f;
    const int trials = 4000;
    int differ = 0;
    for (int trial = 0; trial < trials; ++trial) {
        const Eigen::Vector3f a(u(rng), u(rng), 0.05f * u(rng)), b(u(rng), u(rng), 0.05f * u(rng));
        std::vector<VoxelKey> walked;
        traverse_segment(a, b, inv, [&](const VoxelKey& k) {
            walked.push_back(k);
            return true;
        });
        differ += walked != double_walk(a, b, inv);
    }
    EXPECT_LT(differ, trials / 20);
}

// ---------------------------------------------------------------------------------------------
// Distance: equation 1 and Algorithm 2 in closed form.

TEST(OccupancyDistance, MahalanobisInSphericalCoordinates) {
    const SphericalNoise n{0.05, 0.5 * std::numbers::pi / 180, 1.0 * std::numbers::pi / 180};
    const Eigen::Vector3f sensor(1, 2, 3);
    // 0.15 m further along the beam: 3 sigma in range, D^2 = 9.
    const Eigen::Vector3f p = sensor + Eigen::Vector3f(10, 0, 0);
    const Eigen::Vector3f q = sensor + Eigen::Vector3f(10.15f, 0, 0);
    const Eigen::Vector3f d =
        whiten(to_spherical(p, sensor), n) - whiten(to_spherical(q, sensor), n);
    EXPECT_NEAR(d.squaredNorm(), 9.0, 1e-3);
    // 1 deg in azimuth (2 sigma) and 1 deg in elevation (1 sigma) at the same range.
    const float r = 10.0f, a = static_cast<float>(std::numbers::pi / 180);
    const Eigen::Vector3f s(r * std::cos(a) * std::cos(a), r * std::sin(a) * std::cos(a),
                            r * std::sin(a));
    const Eigen::Vector3f e =
        whiten(to_spherical(p, sensor), n) - whiten(to_spherical(sensor + s, sensor), n);
    // Azimuth as the arc azimuth * cos(elevation): 4 cos^2(1 deg) + 1.
    EXPECT_NEAR(e.squaredNorm(), 4.0 * std::pow(std::cos(a), 2) + 1.0, 1e-3);
    // Algorithm 2 along range: 3 sigma less a half voxel of 0.05 m (1 sigma) leaves 2 sigma.
    EXPECT_NEAR(corrected_distance_sq(d, 10.0f, 0.05f, n), 4.0, 1e-3);
    // Along azimuth: 2 sigma less d / r = 0.0873 rad... here d = 0.0873 m at 10 m is 0.5 deg =
    // 1 sigma, leaving 1 sigma.
    const Eigen::Vector3f az(0, 2.0f, 0);
    EXPECT_NEAR(corrected_distance_sq(az, 10.0f, static_cast<float>(10 * n.sigma_azimuth_rad), n),
                1.0, 1e-4);
    // Inside the voxel's extent: 0.
    EXPECT_EQ(corrected_distance_sq(Eigen::Vector3f(0.5f, 0, 0), 10.0f, 0.05f, n), 0.0f);
    // No correction: the plain squared distance.
    EXPECT_FLOAT_EQ(corrected_distance_sq(Eigen::Vector3f(1, 2, 2), 10.0f, 0.0f, n), 9.0f);
}

TEST(OccupancyDistance, NearestAcrossTheAzimuthSeamAndUnobserved) {
    const SphericalNoise n{0.05, 0.01, 0.01};
    const Eigen::Vector3f sensor(0, 0, 0);
    const float r = 5.0f, a = static_cast<float>(std::numbers::pi) - 0.005f;
    const std::vector<Eigen::Vector3f> set{{r * std::cos(-a), r * std::sin(-a), 0}, {0, 5, 0}};
    const SphericalIndex index(set, sensor, n, 0.5, 1);
    const std::vector<Eigen::Vector3f> q{{r * std::cos(a), r * std::sin(a), 0}, {0, 5.1f, 0}};
    DistanceConfig c;
    c.noise = n;
    auto d = distances(index, q, {}, sensor, c, 1);
    EXPECT_NEAR(d[0], 1.0, 1e-2);  // 0.01 rad apart across the seam: 1 sigma
    EXPECT_NEAR(d[1], 4.0, 1e-2);  // 0.1 m in range: 2 sigma
    const std::vector<std::uint8_t> observed{0, 1};
    d = distances(index, q, observed, sensor, c, 1);
    EXPECT_EQ(d[0], 0.0f);  // Algorithm 1: unobserved means no change
}

// ---------------------------------------------------------------------------------------------
// Visibility on a hand-built map.

TEST(OccupancyVisibility, CrossedVoxelsAndObservedPoints) {
    OccupancyMap map(0.1);
    // Free corridor along x at y = z = 0.05 from x = 0 to 2 m, an occupied voxel at x = 1.05 and
    // one at x = 2.05 (the wall).
    for (int x = 0; x < 20; ++x) map.set({x, 0, 0}, -1.0f);
    map.set({10, 0, 0}, 2.0f);
    map.set({20, 0, 0}, 2.0f);
    map.set({10, 5, 0}, 2.0f);  // off the beam
    VoxelMap<std::uint8_t> occ(0.1);
    for (const VoxelKey& k : map.occupied_keys()) occ.insert(k);
    const std::vector<Eigen::Vector3f> pts{
        {2.05f, 0.05f, 0.05f}, {5.05f, 0.05f, 0.05f}, {1.55f, 0.05f, 0.05f}};
    const Visibility v = cast_visibility(map, occ, pts, {}, {0.05f, 0.05f, 0.05f}, 0.0, 1);
    EXPECT_EQ(v.point_observed[0], 1);  // in the wall voxel
    EXPECT_EQ(v.point_observed[1], 0);  // beyond anything the map saw
    EXPECT_EQ(v.point_observed[2], 1);  // in free space
    EXPECT_EQ(v.voxel_crossed[static_cast<std::size_t>(occ.index_of({10, 0, 0}))], 1);
    EXPECT_EQ(v.voxel_crossed[static_cast<std::size_t>(occ.index_of({20, 0, 0}))], 1);
    EXPECT_EQ(v.voxel_crossed[static_cast<std::size_t>(occ.index_of({10, 5, 0}))], 0);
    // Cut at 1 m: the beams stop before the first occupied voxel.
    const Visibility cut = cast_visibility(map, occ, pts, {}, {0.05f, 0.05f, 0.05f}, 0.9, 1);
    EXPECT_EQ(cut.voxel_crossed[static_cast<std::size_t>(occ.index_of({10, 0, 0}))], 0);
}

// ---------------------------------------------------------------------------------------------
// The method on a hand-built scene: a box removed, another added in space the reference saw.

TEST(OccupancyMethod, FindsAppearingAndDisappearingBoxes) {
    const Eigen::Vector3f lo(-4, -3, -0.5f), hi(5, 4, 2.5f);
    const Eigen::Vector3f old_lo(1, 1, -0.5f), old_hi(1.6f, 1.8f, 0.7f);    // in the reference
    const Eigen::Vector3f new_lo(2, -2, -0.5f), new_hi(2.5f, -1.4f, 0.5f);  // in the scan
    const Eigen::Vector3f o(0.1f, 0.2f, 0.9f), o2(-0.5f, 0.4f, 0.8f);
    const PointCloud ref = posed(scan_room(o, lo, hi, old_lo, old_hi, 200000, 1), o);
    const PointCloud scan = posed(scan_room(o2, lo, hi, new_lo, new_hi, 60000, 2), o2);

    // No pose error here: the beams' own spread (0.5 deg) is the noise. The distance stage per
    // point, before clustering (DynamicClustersAreTheChangedBoxes tests that).
    auto detector = make_detector("occupancy", {{"ground", "false"},
                                                {"sigma_azimuth_deg", "0.5"},
                                                {"sigma_elevation_deg", "0.5"},
                                                {"clusters", "false"}});
    ASSERT_TRUE(detector.ok()) << detector.error().message;
    auto result = detect_change(**detector, ref, scan, Eigen::Isometry3d::Identity(), {});
    ASSERT_TRUE(result.ok()) << result.error().message;
    auto inside = [](const Eigen::Vector3f& p, const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
        return (p.array() >= a.array() - 0.02f).all() && (p.array() <= b.array() + 0.02f).all();
    };
    std::size_t tp = 0, fp = 0, fn = 0;
    for (std::size_t i = 0; i < scan.size(); ++i) {
        const bool truth = inside(scan.points[i], new_lo, new_hi) && scan.points[i].z() > -0.45f;
        const bool got = result->scan_change[i];
        tp += truth && got;
        fp += !truth && got;
        fn += truth && !got;
    }
    EXPECT_GT(tp, 100u);
    EXPECT_GE(static_cast<double>(tp) / (tp + fp), 0.95) << tp << " " << fp;
    EXPECT_GE(static_cast<double>(tp) / (tp + fn), 0.8) << tp << " " << fn;
    // Gone: occupied voxels of the old box the scan's beams crossed.
    std::size_t gtp = 0, gfp = 0, gfn = 0;
    for (std::size_t v = 0; v < result->reference_points.size(); ++v) {
        if (!result->reference_observed[v]) continue;
        const bool truth = inside(result->reference_points[v], old_lo, old_hi) &&
                           result->reference_points[v].z() > -0.4f;
        const bool got = result->reference_change[v];
        gtp += truth && got;
        gfp += !truth && got;
        gfn += truth && !got;
    }
    EXPECT_GT(gtp, 50u);
    EXPECT_GE(static_cast<double>(gtp) / (gtp + gfp), 0.9) << gtp << " " << gfp;
    EXPECT_GE(static_cast<double>(gtp) / (gtp + gfn), 0.8) << gtp << " " << gfn;
    std::vector<std::string> stages;
    for (const auto& t : result->timings) stages.push_back(t.stage);
    for (const char* s : {"ground", "raycast", "appearing", "disappearing"})
        EXPECT_NE(std::find(stages.begin(), stages.end(), s), stages.end()) << s;
}

// zero_inside_voxels against the searched D^2 on the same kind of scene: exactly the observed
// scan points inside an occupied map voxel (keys computed here from the voxel centres) and the
// crossed voxels holding one score 0; every other score is the search's, bit for bit.
TEST(OccupancyMethod, ZeroInsideVoxelsZeroesOnlyTheHits) {
    const Eigen::Vector3f lo(-4, -3, -0.5f), hi(5, 4, 2.5f);
    const Eigen::Vector3f old_lo(1, 1, -0.5f), old_hi(1.6f, 1.8f, 0.7f);
    const Eigen::Vector3f new_lo(2, -2, -0.5f), new_hi(2.5f, -1.4f, 0.5f);
    const Eigen::Vector3f o(0.1f, 0.2f, 0.9f), o2(-0.5f, 0.4f, 0.8f);
    const PointCloud ref = posed(scan_room(o, lo, hi, old_lo, old_hi, 100000, 1), o);
    const PointCloud scan = posed(scan_room(o2, lo, hi, new_lo, new_hi, 30000, 2), o2);
    auto run = [&](const char* zero) {
        auto detector = make_detector("occupancy", {{"ground", "false"},
                                                    {"sigma_azimuth_deg", "0.25"},
                                                    {"sigma_elevation_deg", "0.25"},
                                                    {"clusters", "false"},
                                                    {"zero_inside_voxels", zero}});
        EXPECT_TRUE(detector.ok()) << detector.error().message;
        return detect_change(**detector, ref, scan, Eigen::Isometry3d::Identity(), {});
    };
    auto on = run("true"), off = run("false");
    ASSERT_TRUE(on.ok() && off.ok());
    const float inv = 1.0f / 0.075f;
    std::set<Key3> occupied;
    for (std::size_t v = 0; v < off->reference_points.size(); ++v)
        occupied.insert(tup(voxel_key(off->reference_points[v], inv)));
    const Field* observed = nullptr;
    for (const Field& f : off->scan_fields)
        if (f.name == "observed") observed = &f;
    ASSERT_NE(observed, nullptr);
    const auto seen = observed->as<std::uint8_t>();
    std::set<Key3> held;
    std::size_t inside = 0;
    std::vector<std::uint8_t> hit(scan.size(), 0);
    for (std::size_t i = 0; i < scan.size(); ++i) {
        const Key3 key = tup(voxel_key(scan.points[i], inv));
        hit[i] = seen[i] && occupied.count(key);
        if (hit[i]) held.insert(key);
        inside += hit[i];
        if (hit[i]) {
            EXPECT_EQ(on->scan_score[i], 0.0f) << i;
        } else {
            EXPECT_EQ(std::bit_cast<std::uint32_t>(on->scan_score[i]),
                      std::bit_cast<std::uint32_t>(off->scan_score[i]))
                << i;
        }
        // A flag can only go, at a hit the approximation scored above the threshold (here: a
        // few points 1.5 to 1.7 m from the sensor, whose voxels span 2.5 sigmas of angle).
        if (on->scan_change[i] != off->scan_change[i]) {
            EXPECT_TRUE(hit[i] && off->scan_change[i]) << i;
        }
    }
    EXPECT_GT(inside, scan.size() / 2);  // most points hit the map's surfaces
    std::size_t zeroed = 0;
    for (std::size_t v = 0; v < off->reference_points.size(); ++v) {
        EXPECT_EQ(on->reference_observed[v], off->reference_observed[v]);
        const bool holds = held.count(tup(voxel_key(off->reference_points[v], inv))) > 0;
        if (holds) {
            EXPECT_EQ(on->reference_score[v], 0.0f) << v;
            ++zeroed;
        } else {
            EXPECT_EQ(std::bit_cast<std::uint32_t>(on->reference_score[v]),
                      std::bit_cast<std::uint32_t>(off->reference_score[v]))
                << v;
        }
        if (on->reference_change[v] != off->reference_change[v]) {
            EXPECT_TRUE(holds && off->reference_change[v]) << v;
        }
    }
    EXPECT_GT(zeroed, 1000u);
}

// Clusters (HDBSCAN over the candidates, T_med rule) on the same kind of scene: the dynamic
// clusters are the changed boxes, one appearing and one disappearing, and nothing else; the
// members of static clusters and HDBSCAN's noise are no longer changes.
TEST(OccupancyMethod, DynamicClustersAreTheChangedBoxes) {
    const Eigen::Vector3f lo(-4, -3, -0.5f), hi(5, 4, 2.5f);
    const Eigen::Vector3f old_lo(1, 1, -0.5f), old_hi(1.6f, 1.8f, 0.7f);
    const Eigen::Vector3f new_lo(2, -2, -0.5f), new_hi(2.5f, -1.4f, 0.5f);
    const Eigen::Vector3f o(0.1f, 0.2f, 0.9f), o2(-0.5f, 0.4f, 0.8f);
    const PointCloud ref = posed(scan_room(o, lo, hi, old_lo, old_hi, 200000, 3), o);
    const PointCloud scan = posed(scan_room(o2, lo, hi, new_lo, new_hi, 60000, 4), o2);
    auto detector = make_detector(
        "occupancy",
        {{"ground", "false"}, {"sigma_azimuth_deg", "0.5"}, {"sigma_elevation_deg", "0.5"}});
    ASSERT_TRUE(detector.ok()) << detector.error().message;
    auto result = detect_change(**detector, ref, scan, Eigen::Isometry3d::Identity(), {});
    ASSERT_TRUE(result.ok()) << result.error().message;

    auto within = [](const Cluster& c, const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
        return (c.box_min.array() >= a.array() - 0.1f).all() &&
               (c.box_max.array() <= b.array() + 0.1f).all();
    };
    std::size_t appearing = 0, disappearing = 0;
    for (const Cluster& c : result->clusters) {
        ASSERT_EQ(c.features.size(), kFeatureCount);
        ASSERT_EQ(c.members.size(), c.num_points);
        if (!c.dynamic) continue;
        if (c.appeared) {
            EXPECT_TRUE(within(c, new_lo, new_hi))
                << c.box_min.transpose() << " .. " << c.box_max.transpose();
            appearing += c.num_points;
        } else {
            EXPECT_TRUE(within(c, old_lo, old_hi))
                << c.box_min.transpose() << " .. " << c.box_max.transpose();
            disappearing += c.num_points;
        }
    }
    EXPECT_GT(appearing, 100u);
    EXPECT_GT(disappearing, 50u);
    // Changes are exactly the members of dynamic clusters, on both sides.
    std::vector<std::uint8_t> scan_expected(scan.size(), 0),
        ref_expected(result->reference_change.size(), 0);
    for (const Cluster& c : result->clusters)
        for (std::uint32_t m : c.members)
            (c.appeared ? scan_expected : ref_expected)[m] = c.dynamic;
    EXPECT_EQ(result->scan_change, scan_expected);
    EXPECT_EQ(result->reference_change, ref_expected);
    const Field* label = nullptr;
    for (const Field& f : result->scan_fields)
        if (f.name == "cluster") label = &f;
    ASSERT_NE(label, nullptr);
    std::vector<std::string> stages;
    for (const auto& t : result->timings) stages.push_back(t.stage);
    for (const char* st : {"clustering", "classification"})
        EXPECT_NE(std::find(stages.begin(), stages.end(), st), stages.end()) << st;
}

// Each scanner also sees its own platform (the real room pair: 20 % of each scan within 0.5 m
// of the sensor). Without min_range_m that platform is new wherever the other scan saw free
// space, and it fills the reference map at its sensor; with it, neither, and the box is found
// as before.
TEST(OccupancyMethod, SelfReturnsWithinMinRangeAreLeftOut) {
    const Eigen::Vector3f lo(-4, -3, -0.5f), hi(5, 4, 2.5f);
    const Eigen::Vector3f old_lo(1, 1, -0.5f), old_hi(1.6f, 1.8f, 0.7f);
    const Eigen::Vector3f new_lo(2, -2, -0.5f), new_hi(2.5f, -1.4f, 0.5f);
    const Eigen::Vector3f o(0.1f, 0.2f, 0.9f), o2(-0.6f, 0.5f, 0.8f);
    std::mt19937 rng(8);
    std::uniform_real_distribution<float> u(0, 1);
    auto platform = [&](const Eigen::Vector3f& c, std::vector<Eigen::Vector3f>& pts) {
        const std::size_t first = pts.size();
        for (int i = 0; i < 3000; ++i)
            pts.push_back(c + Eigen::Vector3f(0.4f * u(rng) - 0.2f, 0.4f * u(rng) - 0.2f,
                                              -0.15f - 0.25f * u(rng)));
        return first;
    };
    std::vector<Eigen::Vector3f> ref_points = scan_room(o, lo, hi, old_lo, old_hi, 200000, 5);
    platform(o, ref_points);
    std::vector<Eigen::Vector3f> scan_points = scan_room(o2, lo, hi, new_lo, new_hi, 60000, 6);
    const std::size_t self0 = platform(o2, scan_points);
    const PointCloud ref = posed(std::move(ref_points), o),
                     scan = posed(std::move(scan_points), o2);

    auto run = [&](const char* min_range) {
        auto detector = make_detector("occupancy", {{"ground", "false"},
                                                    {"sigma_azimuth_deg", "0.5"},
                                                    {"sigma_elevation_deg", "0.5"},
                                                    {"clusters", "false"},
                                                    {"min_range_m", min_range}});
        EXPECT_TRUE(detector.ok()) << detector.error().message;
        auto r = detect_change(**detector, ref, scan, Eigen::Isometry3d::Identity(), {});
        EXPECT_TRUE(r.ok()) << r.error().message;
        return std::move(r).value();
    };
    auto count = [&](const ChangeResult& r) {
        std::size_t self_new = 0, self_observed = 0, box_tp = 0, other_fp = 0, map_near = 0;
        const Field* observed = nullptr;
        for (const Field& f : r.scan_fields)
            if (f.name == "observed") observed = &f;
        EXPECT_NE(observed, nullptr);
        for (std::size_t i = 0; i < scan.size(); ++i) {
            const Eigen::Vector3f& p = scan.points[i];
            const bool box = (p.array() >= new_lo.array() - 0.02f).all() &&
                             (p.array() <= new_hi.array() + 0.02f).all() && p.z() > -0.45f;
            if (i >= self0) {
                self_new += r.scan_change[i];
                self_observed += observed->as<std::uint8_t>()[i];
            } else {
                box_tp += box && r.scan_change[i];
                other_fp += !box && r.scan_change[i];
            }
        }
        for (const Eigen::Vector3f& q : r.reference_points) map_near += (q - o).norm() < 0.45f;
        return std::array<std::size_t, 5>{self_new, self_observed, box_tp, other_fp, map_near};
    };
    const auto all = count(run("0"));
    const auto cut = count(run("0.5"));
    std::printf(
        "self new %zu -> %zu, observed %zu -> %zu; box %zu -> %zu, other %zu -> %zu; "
        "map voxels at the reference's platform %zu -> %zu\n",
        all[0], cut[0], all[1], cut[1], all[2], cut[2], all[3], cut[3], all[4], cut[4]);
    // Measured: 218 of the 3000 platform points new, 33 map voxels at the reference's platform.
    EXPECT_GT(all[0], 100u);  // the platform is new where the reference saw free space
    EXPECT_GT(all[4], 10u);   // and the reference's own platform is in its map
    EXPECT_EQ(cut[0], 0u);
    EXPECT_EQ(cut[1], 0u);
    EXPECT_EQ(cut[4], 0u);
    EXPECT_GT(cut[2], 100u);
    EXPECT_GE(static_cast<double>(cut[2]) / static_cast<double>(cut[2] + cut[3]), 0.95);
}

// A driver writes a beam with no return as 0 0 0 in the sensor's frame (7 % of each real
// Velodyne scan): a heap at the sensor, never the scene, even at the default min_range_m of 0.
// Oracle: the run on the clouds without them.
TEST(OccupancyMethod, NoReturnsAtTheSensorAreLeftOutByDefault) {
    const Eigen::Vector3f lo(-4, -3, -0.5f), hi(5, 4, 2.5f);
    const Eigen::Vector3f old_lo(1, 1, -0.5f), old_hi(1.6f, 1.8f, 0.7f);
    const Eigen::Vector3f new_lo(2, -2, -0.5f), new_hi(2.5f, -1.4f, 0.5f);
    const Eigen::Vector3f o(0.1f, 0.2f, 0.9f), o2(-0.6f, 0.5f, 0.8f);
    auto cloud = [](std::vector<Eigen::Vector3f> pts, const Eigen::Vector3f& sensor) {
        PointCloud c;
        c.points = std::move(pts);
        c.width = static_cast<std::uint32_t>(c.size());
        Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
        pose.translation() = sensor.cast<double>();
        c.sensor_pose = pose;
        return c;
    };
    const PointCloud ref = cloud(scan_room(o, lo, hi, old_lo, old_hi, 100000, 5), o);
    const PointCloud scan = cloud(scan_room(o2, lo, hi, new_lo, new_hi, 40000, 6), o2);
    PointCloud ref_zeros = ref, scan_zeros = scan;
    ref_zeros.points.insert(ref_zeros.points.end(), 500, o);
    ref_zeros.width = static_cast<std::uint32_t>(ref_zeros.size());
    scan_zeros.points.insert(scan_zeros.points.end(), 500, o2);
    scan_zeros.width = static_cast<std::uint32_t>(scan_zeros.size());
    auto detector = make_detector("occupancy", {{"ground", "false"}, {"clusters", "false"}});
    ASSERT_TRUE(detector.ok()) << detector.error().message;
    auto plain = detect_change(**detector, ref, scan, Eigen::Isometry3d::Identity(), {});
    auto zeros =
        detect_change(**detector, ref_zeros, scan_zeros, Eigen::Isometry3d::Identity(), {});
    ASSERT_TRUE(plain.ok() && zeros.ok());
    EXPECT_EQ(std::vector<Eigen::Vector3f>(zeros->reference_points),
              std::vector<Eigen::Vector3f>(plain->reference_points));  // the same map
    EXPECT_EQ(zeros->reference_change, plain->reference_change);
    for (std::size_t i = 0; i < scan.size(); ++i)
        ASSERT_EQ(zeros->scan_change[i], plain->scan_change[i]) << i;
    for (std::size_t i = scan.size(); i < scan_zeros.size(); ++i)
        EXPECT_EQ(zeros->scan_change[i], 0) << i;
}

TEST(OccupancyMethod, ReferenceWithoutSensorPoseIsAnError) {
    PointCloud ref;
    ref.points = {{1, 2, 3}};
    ref.width = 1;
    auto detector = make_detector("occupancy", {});
    ASSERT_TRUE(detector.ok());
    auto model = (*detector)->build(ref, {});
    ASSERT_FALSE(model.ok());
    EXPECT_NE(model.error().message.find("sensor pose"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Ground removal against the real labels of the ISPRS filter test (pcl-terrain).

TEST(OccupancyGround, IsprsSample11GroundLabels) {
    SKIP_WITHOUT_REAL_DATA();
    auto all = io::read_cloud(kRoot / "pcl-terrain/samp11-utm.pcd");
    auto gnd = io::read_cloud(kRoot / "pcl-terrain/samp11-utm-ground.pcd");
    ASSERT_TRUE(all.ok() && gnd.ok());
    std::set<std::tuple<double, double, double>> ground_set;
    for (std::size_t i = 0; i < gnd->size(); ++i) {
        const Eigen::Vector3d w = gnd->world(i);
        ground_set.insert({w.x(), w.y(), w.z()});
    }
    // The file holds UTM coordinates in float32 (0.5 m steps in y): work about their mean.
    std::vector<std::uint8_t> truth(all->size());
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < all->size(); ++i) {
        const Eigen::Vector3d w = all->world(i);
        truth[i] = ground_set.count({w.x(), w.y(), w.z()}) > 0;
        mean += w;
    }
    // 21,786 ground points; a few other points repeat a ground point's coordinates.
    EXPECT_NEAR(static_cast<double>(std::count(truth.begin(), truth.end(), 1)), 21786, 10);
    mean /= static_cast<double>(all->size());
    std::vector<Eigen::Vector3f> local(all->size());
    for (std::size_t i = 0; i < all->size(); ++i) local[i] = (all->world(i) - mean).cast<float>();
    // The algorithm is for a ground vehicle; on this airborne tile we drive one over a 5 m grid:
    // a virtual sensor 2 m above the lowest point within 3 m of each grid node labels the points
    // within 15 m, and a point is ground when at least a third of the sensors that saw it say so.
    GroundConfig c;
    c.segments = 36;
    c.bin_size_m = 2.0;
    c.max_slope = 1.0;  // samp11 is a steep, wooded slope
    c.max_rmse_m = 0.5;
    c.max_step_m = 1.0;
    c.max_start_height_m = 1.5;
    c.max_distance_m = 0.5;
    c.sensor_height_m = 2.0;
    std::vector<int> votes(local.size(), 0), seen(local.size(), 0);
    for (float x = -80; x <= 80; x += 5)
        for (float y = -160; y <= 160; y += 5) {
            std::vector<Eigen::Vector3f> pts;
            std::vector<std::size_t> idx;
            float low = std::numeric_limits<float>::infinity();
            for (std::size_t i = 0; i < local.size(); ++i) {
                const float r = (local[i].head<2>() - Eigen::Vector2f(x, y)).norm();
                if (r >= 15) continue;
                pts.push_back(local[i]);
                idx.push_back(i);
                if (r < 3) low = std::min(low, local[i].z());
            }
            if (pts.size() < 10 || !std::isfinite(low)) continue;
            const auto g = segment_ground(pts, Eigen::Vector3f(x, y, low + 2), c, 1);
            for (std::size_t k = 0; k < idx.size(); ++k) {
                ++seen[idx[k]];
                votes[idx[k]] += g[k];
            }
        }
    std::vector<std::uint8_t> got(local.size());
    for (std::size_t i = 0; i < local.size(); ++i) got[i] = seen[i] && 3 * votes[i] >= seen[i];
    std::size_t tp = 0, fp = 0, fn = 0;
    for (std::size_t i = 0; i < truth.size(); ++i) {
        tp += truth[i] && got[i];
        fp += !truth[i] && got[i];
        fn += truth[i] && !got[i];
    }
    const double precision = static_cast<double>(tp) / (tp + fp);
    const double recall = static_cast<double>(tp) / (tp + fn);
    std::printf("ground on ISPRS samp11: precision %.3f recall %.3f\n", precision, recall);
    // Measured: precision 0.932, recall 0.521. Bar: 0.9 and 0.45. Recall is weak: on slopes
    // steeper than the lines allow and under trees the lowest point per bin breaks the lines.
    EXPECT_GE(precision, 0.9);
    EXPECT_GE(recall, 0.45);
}

// ---------------------------------------------------------------------------------------------
// The simulated office (one tilting UTM-30LX sweep as the reference, three scans each with one
// new object, estimated poses with the default localisation error of 7 cm and 0.5 deg).

TEST(OccupancyMethod, SimulatedOffice) {
    auto sim = sim::simulate_scenario("office", 1, {}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    PointCloud reference = sim->reference;
    reference.sensor_pose = sim->stations.front();
    auto detector = make_detector("occupancy", {});
    ASSERT_TRUE(detector.ok());
    auto model = (*detector)->build(reference, {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    // Truth: `change` (new object), `edge` (a mixed pixel: the simulator moved the return between
    // the two surfaces of an edge, labelled with the one it ended nearer to).
    std::size_t tp = 0, fp = 0, fn = 0, fn_solid = 0;
    std::size_t mixed_candidates = 0, mixed_veiled = 0, solid_candidates = 0, solid_veiled = 0;
    for (const sim::SimulatedScan& s : sim->scans) {
        auto result = detect_with_model(**detector, **model, 0, s.cloud, s.estimated_pose, {});
        ASSERT_TRUE(result.ok()) << result.error().message;
        const auto truth = s.cloud.field("change")->as<std::uint8_t>();
        ASSERT_NE(s.cloud.field("edge"), nullptr);
        const auto edge = s.cloud.field("edge")->as<std::uint8_t>();
        const auto veiled_field =
            std::find_if(result->scan_fields.begin(), result->scan_fields.end(),
                         [](const Field& f) { return f.name == "veiled"; });
        ASSERT_NE(veiled_field, result->scan_fields.end());
        const auto veiled = veiled_field->as<std::uint8_t>();
        for (std::size_t i = 0; i < s.cloud.size(); ++i) {
            tp += truth[i] && result->scan_change[i];
            fp += !truth[i] && result->scan_change[i];
            fn += truth[i] && !result->scan_change[i];
            fn_solid += truth[i] && !edge[i] && !result->scan_change[i];
            const bool candidate = result->scan_score[i] > 16.0f;
            (edge[i] ? mixed_candidates : solid_candidates) += candidate;
            (edge[i] ? mixed_veiled : solid_veiled) += candidate && veiled[i];
        }
    }
    const double precision = static_cast<double>(tp) / (tp + fp);
    const double recall = static_cast<double>(tp) / (tp + fn);
    const double solid_recall = static_cast<double>(tp) / (tp + fn_solid);
    std::printf(
        "office, new scan points: precision %.3f recall %.3f, of points not mixed %.3f "
        "(tp %zu fp %zu fn %zu)\n",
        precision, recall, solid_recall, tp, fp, fn);
    std::printf("office, candidates veiled: mixed pixels %zu of %zu, others %zu of %zu\n",
                mixed_veiled, mixed_candidates, solid_veiled, solid_candidates);
    // Measured with the defaults, seeds 1 / 2 / 3: precision 1.000 / 1.000 / 1.000, recall 0.569 /
    // 0.600 / 0.537, over the points that are not mixed pixels 0.636 / 0.664 / 0.607 (seed 1
    // without the veil filter: precision 0.977, recall 0.625; the filter takes out the objects'
    // own mixed pixels, which the truth counts as object). The misses are mostly object parts in
    // space the reference never observed.
    EXPECT_GE(precision, 0.95);
    EXPECT_GE(recall, 0.5);
    EXPECT_GE(solid_recall, 0.58);
    // The veil filter against the simulator's mixed-pixel truth: seeds 1 / 2 / 3 set aside 91 /
    // 93 / 87 % of the mixed pixels among the candidates and 0.7 / 0.6 / 0.4 % of the others.
    EXPECT_GE(static_cast<double>(mixed_veiled), 0.8 * static_cast<double>(mixed_candidates));
    EXPECT_LE(static_cast<double>(solid_veiled), 0.03 * static_cast<double>(solid_candidates));
}
