// Change mapping over hand-built sequences of cluster boxes with known confirmations: n_overlap 2
// and 3, the score-dependent overlap threshold of Equation 4, fringe clusters, kinds kept apart,
// one scan counting once, and scattered noise that is never confirmed.

#include <gtest/gtest.h>

#include <limits>
#include <random>

#include "mapdiff/methods/change_map.hpp"

using namespace mapdiff::change_map;

namespace {

Observation obs(Eigen::Vector3d lo,
                Eigen::Vector3d hi,
                double score = 0.9,
                Kind kind = Kind::Appearing) {
    Observation o;
    o.box = {lo, hi};
    o.score = score;
    o.kind = kind;
    o.point_count = 100;
    return o;
}

Observation unit(double dx = 0.0, double score = 0.9, Kind kind = Kind::Appearing) {
    return obs({dx, 0, 0}, {dx + 1, 1, 1}, score, kind);
}

Config exact(int n_overlap) {
    Config c;
    c.n_overlap = n_overlap;
    c.box_padding_m = 0.0;  // ratios exactly as the boxes give them
    return c;
}

std::vector<std::size_t> ids(const std::vector<Confirmation>& c) {
    std::vector<std::size_t> out;
    for (const auto& x : c) out.push_back(x.cluster);
    return out;
}

}  // namespace

TEST(ChangeMap, OverlapRatio) {
    const Box a{{0, 0, 0}, {2, 1, 1}};
    const Box b{{1, 0, 0}, {3, 1, 1}};
    EXPECT_DOUBLE_EQ(overlap_ratio(a, b), 0.5);
    EXPECT_DOUBLE_EQ(overlap_ratio(a, Box{{0.5, 0.25, 0.25}, {1, 0.75, 0.75}}), 0.0625);
    EXPECT_DOUBLE_EQ(overlap_ratio(a, Box{{5, 5, 5}, {6, 6, 6}}), 0.0);
    EXPECT_DOUBLE_EQ(overlap_ratio(Box{{0, 0, 0}, {1, 1, 0}}, a), 0.0);  // no volume
}

TEST(ChangeMap, NOverlapTwoConfirmsOnTheThirdSighting) {
    // "n_overlap other clusters": with 2, a cluster needs supports from two other scans.
    ChangeMap map;
    const auto cfg = exact(2);
    EXPECT_TRUE(update(map, std::vector{unit(0.0)}, cfg).empty());
    EXPECT_TRUE(update(map, std::vector{unit(0.1)}, cfg).empty());
    const auto c = update(map, std::vector{unit(0.2)}, cfg);
    EXPECT_EQ(ids(c), (std::vector<std::size_t>{0, 1, 2}));
    for (const auto& x : c) EXPECT_EQ(x.status, Status::Support);
    EXPECT_EQ(c[2].scan, 2u);
    // A fourth sighting is confirmed at once; the others are not reported again.
    EXPECT_EQ(ids(update(map, std::vector{unit(0.05)}, cfg)), (std::vector<std::size_t>{3}));
}

TEST(ChangeMap, NOverlapThreeNeedsFourSightings) {
    ChangeMap map;
    const auto cfg = exact(3);
    for (int s = 0; s < 3; ++s) EXPECT_TRUE(update(map, std::vector{unit(0.1 * s)}, cfg).empty());
    EXPECT_EQ(update(map, std::vector{unit(0.3)}, cfg).size(), 4u);
}

TEST(ChangeMap, NOverlapOneConfirmsBothOnTheSecondSighting) {
    ChangeMap map;
    const auto cfg = exact(1);
    EXPECT_TRUE(update(map, std::vector{unit()}, cfg).empty());
    EXPECT_EQ(ids(update(map, std::vector{unit(0.5)}, cfg)), (std::vector<std::size_t>{0, 1}));
}

TEST(ChangeMap, ThresholdFollowsTheScore) {
    // Boxes shifted by half their length overlap by 0.5: supported when 0.5 > 1 - score.
    for (const double score : {0.4, 0.6}) {
        ChangeMap map;
        const auto cfg = exact(1);
        (void)update(map, std::vector{unit(0.0, score)}, cfg);
        const auto c = update(map, std::vector{unit(0.5, score)}, cfg);
        EXPECT_EQ(c.size(), score > 0.5 ? 2u : 0u) << score;
    }
    // Score 0 is never confirmed, even on identical boxes.
    ChangeMap map;
    for (int s = 0; s < 4; ++s)
        EXPECT_TRUE(update(map, std::vector{unit(0.0, 0.0)}, exact(1)).empty());
}

TEST(ChangeMap, RatioUsesTheClustersOwnVolume) {
    // A small box inside a big one: fully covered (ratio 1), while the big one is barely covered.
    ChangeMap map;
    const auto cfg = exact(1);
    (void)update(map, std::vector{obs({0, 0, 0}, {4, 4, 4}, 0.5)}, cfg);
    const auto c = update(map, std::vector{obs({1, 1, 1}, {2, 2, 2}, 0.5)}, cfg);
    EXPECT_EQ(ids(c), (std::vector<std::size_t>{1}));  // the big one is not (1/64 < 0.5)
    EXPECT_EQ(map.clusters[0].status, Status::Candidate);
}

TEST(ChangeMap, FringeClustersJoinASupportCluster) {
    ChangeMap map;
    const auto cfg = exact(2);
    // The object is seen at [0, 1] twice, then at [0, 2] together with a piece at [1.2, 2.2]
    // that no earlier scan saw (no support of its own) but that lies 80 % inside the confirmed
    // box, and a far cluster.
    const auto piece = obs({1.2, 0, 0}, {2.2, 1, 1}, 0.7);
    const auto far = obs({10, 10, 10}, {11, 11, 11}, 0.9);
    (void)update(map, std::vector{unit()}, cfg);
    (void)update(map, std::vector{unit()}, cfg);
    const auto c = update(map, std::vector{obs({0, 0, 0}, {2, 1, 1}), piece, far}, cfg);
    ASSERT_EQ(ids(c), (std::vector<std::size_t>{0, 1, 2, 3}));
    EXPECT_EQ(c[2].status, Status::Support);
    EXPECT_EQ(c[3].status, Status::Fringe);
    EXPECT_EQ(c[3].index_in_scan, 1u);
    EXPECT_EQ(map.clusters[3].supporting_scans, 0u);
    EXPECT_EQ(map.clusters[4].status, Status::Candidate);
    // Later: a piece 60 % inside the support box [0, 2] (one supporting scan, so no support
    // cluster itself) is a fringe; one only 40 % inside with score 0.3 (needs > 70 %) is not.
    const auto later = update(
        map, std::vector{obs({1.6, 0, 0}, {2.6, 1, 1}, 0.3), obs({1.4, 0, 0}, {2.4, 1, 1}, 0.8)},
        cfg);
    ASSERT_EQ(later.size(), 1u);
    EXPECT_EQ(later[0].index_in_scan, 1u);
    EXPECT_EQ(later[0].status, Status::Fringe);
}

TEST(ChangeMap, FringeCanBeSwitchedOff) {
    ChangeMap map;
    auto cfg = exact(2);
    cfg.fringe = false;
    (void)update(map, std::vector{unit()}, cfg);
    (void)update(map, std::vector{unit()}, cfg);
    const auto c = update(
        map, std::vector{obs({0, 0, 0}, {2, 1, 1}), obs({1.2, 0, 0}, {2.2, 1, 1}, 0.7)}, cfg);
    EXPECT_EQ(ids(c), (std::vector<std::size_t>{0, 1, 2}));
}

TEST(ChangeMap, KindsAreKeptApart) {
    ChangeMap map;
    const auto cfg = exact(1);
    (void)update(map, std::vector{unit(0, 0.9, Kind::Appearing)}, cfg);
    EXPECT_TRUE(update(map, std::vector{unit(0, 0.9, Kind::Disappearing)}, cfg).empty());
    EXPECT_EQ(update(map, std::vector{unit(0, 0.9, Kind::Disappearing)}, cfg).size(), 2u);
}

TEST(ChangeMap, OneScanCountsOnceAndNeverSupportsItself) {
    ChangeMap map;
    const auto cfg = exact(2);
    // Two overlapping pieces in one scan do not support each other.
    EXPECT_TRUE(update(map, std::vector{unit(0.0), unit(0.2)}, cfg).empty());
    // Nor do they count twice for a later cluster: it has one supporting scan, not two.
    EXPECT_TRUE(update(map, std::vector{unit(0.1)}, cfg).empty());
    EXPECT_EQ(map.clusters[2].supporting_scans, 1u);
    EXPECT_EQ(map.clusters[0].supporting_scans, 1u);
}

TEST(ChangeMap, ScatteredNoiseIsNeverConfirmed) {
    std::mt19937 rng(1);
    std::uniform_real_distribution<double> u(-100.0, 100.0);
    ChangeMap map;
    Config cfg;  // default padding
    std::size_t confirmed = 0;
    for (int s = 0; s < 50; ++s) {
        std::vector<Observation> scan;
        for (int k = 0; k < 10; ++k) {
            const Eigen::Vector3d lo(u(rng), u(rng), u(rng) * 0.05);
            scan.push_back(obs(lo, lo + Eigen::Vector3d(0.3, 0.3, 0.3), 1.0));
        }
        confirmed += update(map, scan, cfg).size();
    }
    EXPECT_EQ(confirmed, 0u);
    EXPECT_EQ(map.clusters.size(), 500u);
    EXPECT_EQ(map.scans, 50u);
}

TEST(ChangeMap, PaddingGivesFlatClustersAVolume) {
    // One layer of voxel centres: the box has no height.
    const auto flat = obs({0, 0, 1}, {1, 1, 1}, 0.9, Kind::Disappearing);
    ChangeMap a, b;
    Config padded = exact(1);
    padded.box_padding_m = 0.0375;
    (void)update(a, std::vector{flat}, exact(1));
    EXPECT_TRUE(update(a, std::vector{flat}, exact(1)).empty());
    (void)update(b, std::vector{flat}, padded);
    EXPECT_EQ(update(b, std::vector{flat}, padded).size(), 2u);
}

TEST(ChangeMap, SkipsUnusableObservationsButKeepsIndices) {
    ChangeMap map;
    auto cfg = exact(1);
    cfg.min_score = 0.5;
    auto bad = unit();
    bad.box.min.x() = std::nan("");
    (void)update(map, std::vector{bad, unit(0, 0.2), unit()}, cfg);
    ASSERT_EQ(map.clusters.size(), 1u);
    EXPECT_EQ(map.clusters[0].index_in_scan, 2u);
    EXPECT_EQ(validate(cfg), "");
    cfg.n_overlap = 0;
    EXPECT_NE(validate(cfg), "");
}

TEST(ChangeMap, ObservationsFromLabels) {
    const std::vector<Eigen::Vector3f> pts{{0, 0, 0}, {1, 2, 3}, {5, 5, 5}, {-1, 0, 1}, {9, 9, 9}};
    const std::vector<std::int32_t> labels{0, 0, -1, 0, 2};
    const auto obs = observations_from_labels(pts, labels, 3, {10, 0, 0}, Kind::Disappearing);
    ASSERT_EQ(obs.size(), 3u);
    EXPECT_EQ(obs[0].point_count, 3u);
    EXPECT_EQ(obs[0].box.min, Eigen::Vector3d(9, 0, 0));
    EXPECT_EQ(obs[0].box.max, Eigen::Vector3d(11, 2, 3));
    EXPECT_EQ(obs[0].kind, Kind::Disappearing);
    EXPECT_EQ(obs[1].point_count, 0u);
    EXPECT_EQ(obs[2].box.min, Eigen::Vector3d(19, 9, 9));
}

namespace {

// Offline: the statuses the paper's rules give to all clusters of scans 0..t at once.
std::vector<Status> offline(const std::vector<std::vector<Observation>>& scans,
                            std::size_t t,
                            const Config& cfg) {
    struct C {
        Box b;
        Kind k;
        double s;
        std::size_t scan;
    };
    std::vector<C> all;
    const Eigen::Vector3d pad = Eigen::Vector3d::Constant(cfg.box_padding_m);
    for (std::size_t s = 0; s <= t; ++s)
        for (const auto& o : scans[s])
            all.push_back({{o.box.min - pad, o.box.max + pad}, o.kind, o.score, s});
    std::vector<Status> st(all.size(), Status::Candidate);
    auto covers = [&](std::size_t i, std::size_t j) {
        return all[i].k == all[j].k && overlap_ratio(all[i].b, all[j].b) > 1.0 - all[i].s;
    };
    for (std::size_t i = 0; i < all.size(); ++i) {
        std::vector<std::size_t> scans_seen;
        for (std::size_t j = 0; j < all.size(); ++j)
            if (all[j].scan != all[i].scan && covers(i, j) &&
                std::find(scans_seen.begin(), scans_seen.end(), all[j].scan) == scans_seen.end())
                scans_seen.push_back(all[j].scan);
        if (scans_seen.size() >= static_cast<std::size_t>(cfg.n_overlap)) st[i] = Status::Support;
    }
    for (std::size_t i = 0; i < all.size(); ++i) {
        if (st[i] != Status::Candidate) continue;
        for (std::size_t j = 0; j < all.size(); ++j)
            if (j != i && st[j] == Status::Support && covers(i, j)) st[i] = Status::Fringe;
    }
    return st;
}

}  // namespace

TEST(ChangeMap, OnlineMatchesTheRulesAppliedOffline) {
    std::size_t supports = 0, fringes = 0, candidates = 0;
    for (const std::uint32_t seed : {1u, 2u, 3u, 4u}) {
        std::mt19937 rng(seed);
        std::uniform_real_distribution<double> u(0.0, 1.0);
        // A few objects seen with jitter, and noise boxes; random kinds and scores.
        std::vector<Eigen::Vector3d> objects;
        for (int k = 0; k < 5; ++k) objects.emplace_back(10 * u(rng), 10 * u(rng), 0.0);
        std::vector<std::vector<Observation>> scans(12);
        for (auto& scan : scans) {
            const int m = static_cast<int>(6 * u(rng));
            for (int k = 0; k < m; ++k) {
                Eigen::Vector3d lo =
                    u(rng) < 0.7 ? Eigen::Vector3d(objects[std::size_t(5 * u(rng)) % 5] +
                                                   Eigen::Vector3d(0.4 * u(rng), 0.4 * u(rng), 0))
                                 : Eigen::Vector3d(10 * u(rng), 10 * u(rng), 0);
                const Eigen::Vector3d size(0.3 + u(rng), 0.3 + u(rng), 0.3 + u(rng));
                scan.push_back(obs(lo, lo + size, u(rng),
                                   u(rng) < 0.8 ? Kind::Appearing : Kind::Disappearing));
            }
        }
        for (const int n_overlap : {1, 2, 3}) {
            Config cfg;
            cfg.n_overlap = n_overlap;
            ChangeMap map;
            std::vector<Status> before;
            for (std::size_t t = 0; t < scans.size(); ++t) {
                const auto got = update(map, scans[t], cfg);
                const auto want = offline(scans, t, cfg);
                ASSERT_EQ(map.clusters.size(), want.size());
                std::vector<std::size_t> expected_new;
                for (std::size_t i = 0; i < want.size(); ++i) {
                    EXPECT_EQ(map.clusters[i].status, want[i])
                        << "seed " << seed << " scan " << t << " cluster " << i;
                    const bool was = i < before.size() && before[i] != Status::Candidate;
                    if (want[i] != Status::Candidate && !was) expected_new.push_back(i);
                }
                EXPECT_EQ(ids(got), expected_new) << "seed " << seed << " scan " << t;
                before = want;
            }
            for (const auto& c : map.clusters) {
                supports += c.status == Status::Support;
                fringes += c.status == Status::Fringe;
                candidates += c.status == Status::Candidate;
            }
        }
    }
    // The sequences exercise all three outcomes.
    EXPECT_GT(supports, 0u);
    EXPECT_GT(fringes, 0u);
    EXPECT_GT(candidates, 0u);
}

// The detector's clusters as the change map takes them: only dynamic ones, boxes moved to the
// world by the origin; a hand-made sortie of one object seen in three scans and a false alarm
// seen once is confirmed exactly at the third scan with n_overlap 2.
TEST(ChangeMapClusters, DynamicClustersOfASortieAreConfirmedWhenSeenOftenEnough) {
    auto cluster = [](float x, bool dynamic, bool appeared = true) {
        mapdiff::Cluster c;
        c.box_min = Eigen::Vector3f(x, 0, 0);
        c.box_max = Eigen::Vector3f(x + 1, 1, 1);
        c.dynamic = dynamic;
        c.appeared = appeared;
        c.score = 0.8f;
        c.num_points = 50;
        return c;
    };
    const Eigen::Vector3d origin(100, 0, 0);
    std::vector<std::size_t> taken;
    const std::vector<mapdiff::Cluster> first{cluster(0, true), cluster(0, false, false),
                                              cluster(7, true)};
    const auto obs = observations_from_clusters(first, origin, &taken);
    ASSERT_EQ(obs.size(), 2u);
    EXPECT_EQ(taken, (std::vector<std::size_t>{0, 2}));
    EXPECT_DOUBLE_EQ(obs[0].box.min.x(), 100.0);
    EXPECT_DOUBLE_EQ(obs[0].score, 0.8f);

    ChangeMap map;
    const Config cfg = exact(2);
    EXPECT_TRUE(update(map, obs, cfg).empty());
    EXPECT_TRUE(
        update(map, observations_from_clusters(std::vector{cluster(0.1f, true)}, origin), cfg)
            .empty());
    // A static cluster on the object does not count.
    EXPECT_TRUE(update(map, observations_from_clusters(std::vector{cluster(0, false)}, origin), cfg)
                    .empty());
    const auto third =
        update(map, observations_from_clusters(std::vector{cluster(-0.1f, true)}, origin), cfg);
    // All three observations of the object are confirmed now (each has two supports); the false
    // alarm at x 7 never is.
    std::vector<std::size_t> got;
    for (const auto& c : third) got.push_back(c.scan);
    std::sort(got.begin(), got.end());
    EXPECT_EQ(got, (std::vector<std::size_t>{0, 1, 3}));
    for (const auto& c : map.clusters) {
        if (c.observation.box.min.x() > 105) {
            EXPECT_EQ(c.status, Status::Candidate);
        }
    }
}

// The evidence rule: a cluster with its n_overlap supports is confirmed only once its own score
// plus the best supporting score of each supporting scan reaches evidence_min.
TEST(ChangeMap, EvidenceWaitsForEnoughAgreeingScores) {
    ChangeMap map;
    auto cfg = exact(2);
    cfg.evidence_min = 1.5;
    // Three identical boxes at 0.4 (Equation 4 holds: overlap 1 > 0.6): 0.4 * 3 = 1.2 < 1.5.
    for (int s = 0; s < 3; ++s) EXPECT_TRUE(update(map, std::vector{unit(0, 0.4)}, cfg).empty());
    EXPECT_EQ(map.clusters[0].supporting_scans, 2u);
    EXPECT_NEAR(map.clusters[0].evidence, 1.2, 1e-12);
    // A fourth gives every one of them 1.6: all four confirmed now.
    EXPECT_EQ(ids(update(map, std::vector{unit(0, 0.4)}, cfg)),
              (std::vector<std::size_t>{0, 1, 2, 3}));
    // Without the rule the paper's one confirms on the third sighting.
    ChangeMap paper;
    for (int s = 0; s < 2; ++s) (void)update(paper, std::vector{unit(0, 0.4)}, exact(2));
    EXPECT_EQ(update(paper, std::vector{unit(0, 0.4)}, exact(2)).size(), 3u);
}

TEST(ChangeMap, EvidenceTakesTheBestSupportOfEachScanOnce) {
    // Scan 1 holds two supports of cluster 0 (0.3 and 0.9, in either order): it adds 0.9, not
    // 1.2, so cluster 0 has 0.5 + 0.9 + 0.5 = 1.9 after scan 2.
    for (const bool best_first : {false, true}) {
        for (const double need : {1.9, 2.0}) {
            ChangeMap map;
            auto cfg = exact(2);
            cfg.evidence_min = need;
            (void)update(map, std::vector{unit(0, 0.5)}, cfg);
            const auto a = unit(0, 0.3), b = unit(0, 0.9);
            (void)update(map, best_first ? std::vector{b, a} : std::vector{a, b}, cfg);
            (void)update(map, std::vector{unit(0, 0.5)}, cfg);
            EXPECT_NEAR(map.clusters[0].evidence, 1.9, 1e-12);
            EXPECT_EQ(map.clusters[0].supporting_scans, 2u);
            EXPECT_EQ(map.clusters[0].status == Status::Support, need <= 1.9 + 1e-9)
                << need << " " << best_first;
        }
    }
}

TEST(ChangeMap, ValidateNamesABadEvidenceMinimum) {
    Config c;
    EXPECT_EQ(validate(c), "");
    c.evidence_min = -1;
    EXPECT_EQ(validate(c), "change_map: evidence_min must be finite and >= 0");
    c.evidence_min = std::numeric_limits<double>::quiet_NaN();
    EXPECT_NE(validate(c), "");
}
