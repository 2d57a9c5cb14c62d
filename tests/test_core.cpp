// Core types against brute force and closed forms.

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <random>
#include <tuple>

#include "mapdiff/core/downsample.hpp"
#include "mapdiff/core/kdtree.hpp"
#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/core/voxel.hpp"
#include "mapdiff/core/voxel_counts.hpp"

using namespace mapdiff;

namespace {

std::vector<Eigen::Vector3f> random_points(std::size_t n, std::uint32_t seed, float extent = 5.0f) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-extent, extent);
    std::vector<Eigen::Vector3f> pts(n);
    for (auto& p : pts) p = {u(rng), u(rng), u(rng)};
    return pts;
}

Neighbor brute_nearest(const std::vector<Eigen::Vector3f>& pts, const Eigen::Vector3f& q) {
    Neighbor best;
    for (std::size_t i = 0; i < pts.size(); ++i) {
        if (!is_finite(pts[i])) continue;
        const float d = (pts[i] - q).squaredNorm();
        if (d < best.distance_sq) best = {static_cast<std::int64_t>(i), d};
    }
    return best;
}

}  // namespace

TEST(Field, StoresEveryTypeExactly) {
    Field f("v", ScalarType::Int16, 3);
    f.set(0, -32768);
    f.set(1, 32767);
    f.set(2, 7);
    EXPECT_EQ(f.get(0), -32768);
    EXPECT_EQ(f.get(1), 32767);
    EXPECT_EQ(f.as<std::int16_t>()[2], 7);
    Field d("t", ScalarType::Float64, 1);
    d.set(0, 123456789.123456789);
    EXPECT_EQ(d.get(0), 123456789.123456789);
    EXPECT_EQ(scalar_size(ScalarType::UInt64), 8u);
}

TEST(PointCloud, AddSelectAndConsistency) {
    PointCloud c;
    c.points = random_points(10, 1);
    c.width = 10;
    auto& f = c.add_field("intensity", ScalarType::UInt16);
    for (std::size_t i = 0; i < 10; ++i) f.set(i, 100 + i);
    EXPECT_TRUE(check_consistency(c).empty());
    const std::vector<std::size_t> idx{7, 2, 2};
    PointCloud s = select(c, idx);
    ASSERT_EQ(s.size(), 3u);
    EXPECT_EQ(s.points[0], c.points[7]);
    EXPECT_EQ(s.field("intensity")->get(1), 102);
    c.fields[0].resize(9);
    EXPECT_NE(check_consistency(c).find("intensity"), std::string::npos);
    c.fields[0].resize(10);
    c.width = 3;
    c.height = 4;
    EXPECT_NE(check_consistency(c).find("organized"), std::string::npos);
}

TEST(KdTree, NearestMatchesBruteForce) {
    auto pts = random_points(3000, 2);
    pts[5] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
    const KdTree tree(pts);
    EXPECT_EQ(tree.size(), pts.size() - 1);
    for (const auto& q : random_points(300, 3, 6.0f)) {
        const Neighbor got = tree.nearest(q);
        const Neighbor want = brute_nearest(pts, q);
        EXPECT_EQ(got.index, want.index);
        EXPECT_FLOAT_EQ(got.distance_sq, want.distance_sq);
        // With a radius: found exactly when the true nearest is closer than it.
        const Neighbor bounded = tree.nearest(q, 0.3f);
        if (want.distance_sq < 0.09f)
            EXPECT_EQ(bounded.index, want.index);
        else
            EXPECT_EQ(bounded.index, -1);
    }
}

TEST(KdTree, RadiusAndKnnMatchBruteForce) {
    const auto pts = random_points(2000, 4);
    const KdTree tree(pts);
    std::vector<Neighbor> out;
    for (const auto& q : random_points(50, 5)) {
        tree.radius(q, 1.0f, out);
        std::vector<std::int64_t> want;
        for (std::size_t i = 0; i < pts.size(); ++i)
            if ((pts[i] - q).squaredNorm() < 1.0f) want.push_back(static_cast<std::int64_t>(i));
        std::vector<std::int64_t> got;
        for (const auto& n : out) got.push_back(n.index);
        std::sort(got.begin(), got.end());
        EXPECT_EQ(got, want);
        tree.knn(q, 5, out);
        ASSERT_EQ(out.size(), 5u);
        EXPECT_EQ(out[0].index, brute_nearest(pts, q).index);
        for (std::size_t k = 1; k < out.size(); ++k)
            EXPECT_LE(out[k - 1].distance_sq, out[k].distance_sq);
    }
}

TEST(KdTree, EmptyCloudFindsNothing) {
    std::vector<Eigen::Vector3f> none;
    const KdTree tree(none);
    EXPECT_EQ(tree.nearest({0, 0, 0}).index, -1);
}

TEST(VoxelMap, KeysCentresAndFlatStorage) {
    EXPECT_EQ(voxel_key({-0.01f, 0.0f, 0.99f}, 1.0f), (VoxelKey{-1, 0, 0}));
    EXPECT_TRUE(voxel_center({-1, 0, 2}, 0.5f).isApprox(Eigen::Vector3f(-0.25f, 0.25f, 1.25f)));
    VoxelMap<int> map(0.5);
    map[{1, 2, 3}] += 4;
    map[{1, 2, 3}] += 1;
    map[{-1, 0, 0}] = 9;
    ASSERT_EQ(map.size(), 2u);
    EXPECT_EQ(*map.find({1, 2, 3}), 5);
    EXPECT_EQ(map.index_of({-1, 0, 0}), 1);
    EXPECT_EQ(map.find({0, 0, 0}), nullptr);
    EXPECT_EQ(map.keys()[0], (VoxelKey{1, 2, 3}));
    EXPECT_EQ(neighbourhood27().size(), 27u);
}

TEST(Downsample, CentroidsMatchBruteForce) {
    PointCloud c;
    c.points = random_points(5000, 6, 2.0f);
    const double voxel = 0.5;
    const PointCloud d = voxel_downsample(c, voxel);
    std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3d, int>> want;
    for (const auto& p : c.points) {
        auto& [sum, n] = want[{int(std::floor(p.x() / voxel)), int(std::floor(p.y() / voxel)),
                               int(std::floor(p.z() / voxel))}];
        if (n == 0) sum.setZero();
        sum += p.cast<double>();
        ++n;
    }
    ASSERT_EQ(d.size(), want.size());
    for (const auto& p : d.points) {
        const auto key =
            std::make_tuple(int(std::floor(p.x() / voxel)), int(std::floor(p.y() / voxel)),
                            int(std::floor(p.z() / voxel)));
        ASSERT_TRUE(want.count(key));
        const auto& [sum, n] = want[key];
        EXPECT_LT((p.cast<double>() - sum / n).norm(), 1e-5);
    }
}

TEST(Transform, LargeOriginKeepsMillimetres) {
    PointCloud c;
    c.origin = {512345.0, 5401234.0, 100.0};
    c.points = {{0.001f, 0.002f, 0.003f}, {10.0f, -5.0f, 2.0f}};
    // Rotate 90 degrees about z around the world origin, then translate.
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    pose.translation() = Eigen::Vector3d(1.0, 2.0, 3.0);
    const Eigen::Vector3d new_origin(-5401230.0, 512350.0, 103.0);
    const PointCloud t = transform_to_origin(c, pose, new_origin);
    for (std::size_t i = 0; i < c.size(); ++i)
        EXPECT_LT((t.world(i) - pose * c.world(i)).norm(), 1e-3);
    // Identity back to the own origin is exact.
    const PointCloud same = transformed(c, Eigen::Isometry3d::Identity());
    EXPECT_EQ(same.points, c.points);
}

TEST(Transform, ConcatenateKeepsOrderAndCommonFields) {
    PointCloud a, b;
    a.points = {{1, 2, 3}};
    a.origin = {100, 0, 0};
    a.add_field("intensity", ScalarType::Float32).set(0, 5);
    a.add_field("ring", ScalarType::UInt16);
    b.points = {{0, 0, 0}, {1, 1, 1}};
    b.origin = {200, 0, 0};
    b.add_field("intensity", ScalarType::Float32).set(1, 7);
    const std::vector<PointCloud> both{a, b};
    std::vector<std::string> dropped;
    const PointCloud c = concatenate(both, &dropped);
    ASSERT_EQ(c.size(), 3u);
    EXPECT_EQ(dropped, std::vector<std::string>{"ring"});
    EXPECT_TRUE(c.world(1).isApprox(Eigen::Vector3d(200, 0, 0)));
    EXPECT_EQ(c.field("intensity")->get(2), 7);
}

TEST(Parallel, VisitsEveryIndexOnce) {
    std::vector<int> hits(100000, 0);
    parallel_for_chunks(hits.size(), 0, [&](std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i) ++hits[i];
    });
    EXPECT_TRUE(std::all_of(hits.begin(), hits.end(), [](int h) { return h == 1; }));
}

TEST(VoxelCounts, DenseAndSparseAgreeWithBruteForce) {
    auto pts = random_points(4000, 9, 3.0f);
    pts[17] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
    const VoxelCounts dense = VoxelCounts::of(pts, 0.5, 0);
    const VoxelCounts sparse = VoxelCounts::of(pts, 0.5, 0, /*max_dense_voxels=*/0);
    EXPECT_TRUE(dense.dense());
    EXPECT_FALSE(sparse.dense());
    std::map<std::tuple<int, int, int>, std::uint32_t> want;
    for (const auto& p : pts)
        if (is_finite(p))
            ++want[{int(std::floor(p.x() / 0.5f)), int(std::floor(p.y() / 0.5f)),
                    int(std::floor(p.z() / 0.5f))}];
    for (const VoxelCounts* c : {&dense, &sparse}) {
        ASSERT_EQ(c->size(), want.size());
        for (std::size_t v = 0; v < c->size(); ++v) {
            const VoxelKey k = c->keys()[v];
            EXPECT_EQ(c->counts()[v], (want[{k.x, k.y, k.z}]));
            EXPECT_EQ(c->count(k), c->counts()[v]);
        }
        EXPECT_EQ(c->count({1000, 0, 0}), 0u);
        EXPECT_EQ(c->point_voxel()[17], -1);
        EXPECT_EQ(c->keys()[c->point_voxel()[0]], voxel_key(pts[0], 2.0f));
    }
    // Same numbering (first-point order) whichever backend counted.
    EXPECT_EQ(dense.keys(), sparse.keys());
    EXPECT_EQ(dense.point_voxel(), sparse.point_voxel());
}
