// Presence over a sortie (methods/presence.hpp) and change mapping's presence limit: the share of
// a disappearing cluster's members earlier scans saw in place against counts known by
// construction, causality (a scan's own sightings do not count for it), and on a hand-built
// scene through OnlineDetector: a removed plate never seen in place has share 0, the same plate
// after a scan that saw it in place has share 1.

#include <gtest/gtest.h>

#include <vector>

#include "mapdiff/methods/change_map.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/presence.hpp"
#include "mapdiff/methods/registry.hpp"
#include "wall_plate_test_util.hpp"

using namespace mapdiff;

namespace {

// Six reference entries: the centres of 1 m voxels (v, 0, 0), v = 0..5.
ChangeResult result_of_six() {
    ChangeResult r;
    std::vector<Eigen::Vector3f> centres;
    for (int v = 0; v < 6; ++v) centres.emplace_back(float(v) + 0.5f, 0.5f, 0.5f);
    r.reference_points = std::move(centres);
    return r;
}

Cluster gone_cluster(std::vector<std::uint32_t> members) {
    Cluster c;
    c.appeared = false;
    c.members = std::move(members);
    c.num_points = static_cast<std::uint32_t>(c.members.size());
    return c;
}

// Scan points in the voxels of the entries listed (two in the first, to count a voxel once).
std::vector<Eigen::Vector3f> points_in(std::vector<int> entries) {
    std::vector<Eigen::Vector3f> p;
    for (int v : entries) p.emplace_back(float(v) + 0.3f, 0.6f, 0.2f);
    if (!entries.empty()) p.emplace_back(float(entries.front()) + 0.9f, 0.1f, 0.9f);
    p.emplace_back(20.0f, 0.5f, 0.5f);  // in no entry's voxel
    return p;
}

}  // namespace

TEST(Presence, ShareOfMembersEarlierScansSawInPlace) {
    Presence memory;
    // Scan 0 has points in the voxels of entries 0 and 3. Its own cluster on {0, 3} gets share
    // 0: no earlier scan saw them.
    ChangeResult r0 = result_of_six();
    r0.clusters.push_back(gone_cluster({0, 3}));
    note_presence(memory, r0, points_in({0, 3}), 1.0);
    EXPECT_FLOAT_EQ(r0.clusters[0].seen_in_place, 0.0f);
    // Scan 1: a cluster on {0, 1, 3, 4}: 0 and 3 seen in place before, so 0.5; an appearing
    // cluster is left alone. Scan 1 hits 4, which counts from scan 2 on.
    ChangeResult r1 = result_of_six();
    r1.clusters.push_back(gone_cluster({0, 1, 3, 4}));
    Cluster appeared = gone_cluster({0, 3});
    appeared.appeared = true;
    r1.clusters.push_back(appeared);
    note_presence(memory, r1, points_in({4}), 1.0);
    EXPECT_FLOAT_EQ(r1.clusters[0].seen_in_place, 0.5f);
    EXPECT_FLOAT_EQ(r1.clusters[1].seen_in_place, 0.0f);
    ChangeResult r2 = result_of_six();
    r2.clusters.push_back(gone_cluster({0, 1, 3, 4}));
    note_presence(memory, r2, points_in({}), 1.0);
    EXPECT_FLOAT_EQ(r2.clusters[0].seen_in_place, 0.75f);
    EXPECT_EQ(memory.seen, (std::vector<std::uint16_t>{1, 0, 0, 1, 1, 0}));
    // A result of another model (other entry count) changes nothing.
    ChangeResult other;
    other.reference_points = std::vector<Eigen::Vector3f>{{0.5f, 0.5f, 0.5f}};
    other.clusters.push_back(gone_cluster({0}));
    note_presence(memory, other, points_in({0}), 1.0);
    EXPECT_FLOAT_EQ(other.clusters[0].seen_in_place, 0.0f);
    EXPECT_EQ(memory.seen.size(), 6u);
    // Entries that are not centres of the given voxels (another resolution): no memory at all.
    Presence fresh;
    ChangeResult off = result_of_six();
    note_presence(fresh, off, points_in({0}), 0.3);
    EXPECT_TRUE(fresh.seen.empty());
}

// The same disappearing box in three scans confirms it at n_overlap 2; with the presence limit
// 0.5 a box seen in place 0.8 is never mapped, one seen 0.4 still is, and appearing boxes are
// not judged by it.
TEST(ChangeMap, PresenceLimitLeavesOutClustersSeenInPlace) {
    auto scan = [](double seen, change_map::Kind kind) {
        change_map::Observation o;
        o.box = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1)};
        o.score = 0.9;
        o.kind = kind;
        o.point_count = 50;
        o.seen_in_place = seen;
        return std::vector<change_map::Observation>{o};
    };
    for (double limit : {1.0, 0.5})
        for (double seen : {0.8, 0.4})
            for (auto kind : {change_map::Kind::Disappearing, change_map::Kind::Appearing}) {
                change_map::Config c;
                c.max_seen_in_place = limit;
                change_map::ChangeMap map;
                std::size_t confirmed = 0;
                for (int s = 0; s < 3; ++s)
                    confirmed += change_map::update(map, scan(seen, kind), c).size();
                const bool left_out = kind == change_map::Kind::Disappearing && seen > limit;
                EXPECT_EQ(confirmed, left_out ? 0u : 3u) << limit << " " << seen;
            }
    change_map::Config bad;
    bad.max_seen_in_place = 1.5;
    EXPECT_NE(change_map::validate(bad), "");
}

// A wall at x = 3 m and a plate at x = 2 m in front of part of it, seen from the origin; the
// scans are taken from there too. Through OnlineDetector (occupancy, every cluster kept): with
// the plate gone in the first scan, its cluster has share 0 (never seen in place); a scan that
// sees the plate in place first gives the plate's cluster in the next scan share 1.
TEST(Presence, OnlineDetectorRemembersWhatEarlierScansSaw) {
    const auto [with_plate, without] = test::wall_and_plate();
    auto detector = make_detector("occupancy", {{"ground", "false"},
                                                {"veil_filter", "false"},
                                                {"classifier", "none"},
                                                {"sigma_azimuth_deg", "0.25"},
                                                {"sigma_elevation_deg", "0.25"}});
    ASSERT_TRUE(detector.ok()) << detector.error().message;
    // The plate's cluster: the disappearing one with most members near x = 2.
    auto plate_share = [](const ChangeResult& r) {
        const Cluster* best = nullptr;
        for (const Cluster& c : r.clusters) {
            if (c.appeared || c.box_max.x() > 2.2f || c.box_min.x() < 1.8f) continue;
            if (!best || c.members.size() > best->members.size()) best = &c;
        }
        EXPECT_NE(best, nullptr);
        return best ? best->seen_in_place : -1.0f;
    };
    OnlineDetector online(**detector);
    online.track_presence(true);
    ASSERT_TRUE(online.build(with_plate, {}).ok());
    auto first = online.detect(without, {});
    ASSERT_TRUE(first.ok()) << first.error().message;
    EXPECT_FLOAT_EQ(plate_share(*first), 0.0f);
    auto second = online.detect(without, {});
    ASSERT_TRUE(second.ok());
    EXPECT_FLOAT_EQ(plate_share(*second), 0.0f);  // gone in both: never in place

    ASSERT_TRUE(online.build(with_plate, {}).ok());  // a fresh sortie forgets
    auto in_place = online.detect(with_plate, {});
    ASSERT_TRUE(in_place.ok());
    auto after = online.detect(without, {});
    ASSERT_TRUE(after.ok());
    EXPECT_GT(plate_share(*after), 0.9f);
}
