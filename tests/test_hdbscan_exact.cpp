// The faster k-NN and Boruvka of round 9 (branch hdb12) against the code they replaced, frozen in
// hdbscan_reference.hpp: not only the same weights (test_hdbscan checks those against Prim) but
// the very same edges in the same order, so that where several spanning trees are equally light
// the same one is found, and labels, cluster ids, probabilities and stabilities are bit for bit
// those of before. The inputs are made for ties: voxel centres on a grid, coordinates rounded to
// a quarter metre, exact duplicates, blobs beside them.

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "hdbscan_reference.hpp"
#include "mapdiff/methods/hdbscan.hpp"

using namespace mapdiff;
using Pts = std::vector<Eigen::Vector3f>;

namespace {

enum class Kind { Voxels, Mixed, Rounded };

Pts tied_set(Kind kind, std::uint32_t seed, std::size_t n) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-3.f, 3.f);
    std::uniform_int_distribution<int> cell(0, 11);
    std::uniform_int_distribution<int> pick(0, 9);
    std::normal_distribution<float> g(0.f, 0.3f);
    Pts p;
    while (p.size() < n) {
        const int r = pick(rng);
        const bool dup = r == 0 && !p.empty();
        if (dup && kind != Kind::Rounded) {
            p.push_back(p[std::uniform_int_distribution<std::size_t>(0, p.size() - 1)(rng)]);
        } else if (kind == Kind::Voxels) {  // 7.5 cm voxel centres: nearly every distance ties
            p.emplace_back(0.075f * (float(cell(rng)) + 0.5f), 0.075f * (float(cell(rng)) + 0.5f),
                           0.075f * (float(cell(rng) % 4) + 0.5f));
        } else if (kind == Kind::Mixed) {
            if (r < 4)
                p.emplace_back(1.f + g(rng), g(rng), g(rng));
            else if (r < 7)
                p.emplace_back(u(rng), u(rng), u(rng));
            else
                p.emplace_back(0.1f * float(cell(rng)), 0.1f * float(cell(rng)),
                               0.1f * float(cell(rng) % 3));
        } else {  // a quarter-metre lattice, duplicates by collision
            p.emplace_back(std::round(u(rng) * 4.f) / 4.f, std::round(u(rng) * 4.f) / 4.f,
                           std::round(u(rng)) / 4.f);
        }
    }
    return p;
}

void expect_same_as_before(const Pts& pts, int min_cluster_size, int min_samples) {
    const auto core = hdbscan::core_distances(pts, min_samples, 1);
    const auto ref_core = hdbscan_reference::core_distances(pts, min_samples);
    ASSERT_EQ(core, ref_core);
    const auto mst = hdbscan::mutual_reachability_mst(pts, core);
    const auto ref_mst = hdbscan_reference::mutual_reachability_mst(pts, ref_core);
    ASSERT_EQ(mst.size(), ref_mst.size());
    for (std::size_t i = 0; i < mst.size(); ++i) {
        ASSERT_EQ(mst[i].a, ref_mst[i].a) << "edge " << i;
        ASSERT_EQ(mst[i].b, ref_mst[i].b) << "edge " << i;
        ASSERT_EQ(mst[i].distance, ref_mst[i].distance) << "edge " << i;
    }
    // The path cluster() takes, where the k-NN pass's neighbours stand in for some searches.
    for (const int threads : {1, 2}) {
        const auto fused = hdbscan::mutual_reachability_mst(pts, min_samples, threads);
        ASSERT_EQ(fused.size(), ref_mst.size());
        for (std::size_t i = 0; i < fused.size(); ++i) {
            ASSERT_EQ(fused[i].a, ref_mst[i].a) << "edge " << i << " threads " << threads;
            ASSERT_EQ(fused[i].b, ref_mst[i].b) << "edge " << i << " threads " << threads;
            ASSERT_EQ(fused[i].distance, ref_mst[i].distance) << "edge " << i;
        }
    }
    // The whole pipeline, against the old edges through the (unchanged) later stages.
    for (const auto sel : {hdbscan::Selection::ExcessOfMass, hdbscan::Selection::Leaf}) {
        hdbscan::Config cfg;
        cfg.min_cluster_size = min_cluster_size;
        cfg.min_samples = min_samples;
        cfg.selection = sel;
        cfg.allow_single_cluster = true;
        cfg.threads = 2;
        const auto r = hdbscan::cluster(pts, cfg);
        ASSERT_TRUE(r.ok());
        const auto ref =
            hdbscan::extract(hdbscan::condense(pts.size(), ref_mst, min_cluster_size), cfg);
        EXPECT_EQ(r->labels, ref.labels);
        EXPECT_EQ(r->probabilities, ref.probabilities);
        EXPECT_EQ(r->stabilities, ref.stabilities);
        EXPECT_EQ(r->cluster_count, ref.cluster_count);
    }
}

}  // namespace

TEST(HdbscanExact, SameEdgesAsBeforeOnTiedSets) {
    int cases = 0;
    for (const Kind kind : {Kind::Voxels, Kind::Mixed, Kind::Rounded})
        for (std::uint32_t seed = 1; seed <= 12; ++seed)
            for (const int ms : {1, 3, 5, 8}) {
                const std::size_t n = 20 + (seed * 131) % 900;
                SCOPED_TRACE(testing::Message() << "kind " << int(kind) << " seed " << seed << " n "
                                                << n << " min_samples " << ms);
                expect_same_as_before(tied_set(kind, seed, n), 5, ms);
                ++cases;
            }
    EXPECT_EQ(cases, 144);
}

TEST(HdbscanExact, SameEdgesAsBeforeOnLargerSets) {
    // Deep trees and many Boruvka rounds: the per-point caches are reused across rounds there.
    for (const Kind kind : {Kind::Voxels, Kind::Mixed, Kind::Rounded})
        for (const int ms : {2, 5}) {
            SCOPED_TRACE(testing::Message() << "kind " << int(kind) << " min_samples " << ms);
            expect_same_as_before(tied_set(kind, 77, 4000), 10, ms);
        }
}

TEST(HdbscanExact, SameEdgesAsBeforeOnFewAndEqualPoints) {
    for (std::size_t n = 2; n <= 40; n += 7) {
        expect_same_as_before(Pts(n, Eigen::Vector3f(1.f, 2.f, 3.f)), 2, 3);
        Pts two(n, Eigen::Vector3f::Zero());
        for (std::size_t i = 0; i < n; i += 2) two[i] = Eigen::Vector3f(0.5f, 0.f, 0.f);
        expect_same_as_before(two, 2, 1);
    }
}
