// Change mapping's hash grid (box_grid.hpp) and retiring, against brute force: the grid returns
// every stored box that overlaps a query box (all stored boxes tested), and update() gives what
// the linear scan over every stored cluster gave before the grid (kept here verbatim as the
// oracle, with retiring applied by a scan over all clusters): the same confirmations in the same
// order, the same statuses, support counts and evidence sums (to the bit), on random streams of
// overlapping clusters of both kinds, with huge boxes, flat boxes, unusable ones and a rule
// changed during the sortie.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "mapdiff/methods/change_map.hpp"

using namespace mapdiff::change_map;

namespace oracle {

// change_map.cpp's update() before the grid, with retiring as a scan over all clusters.
double volume(const Box& b) {
    const Eigen::Vector3d e = (b.max - b.min).cwiseMax(0.0);
    return e.x() * e.y() * e.z();
}

double intersection_volume(const Box& a, const Box& b) {
    const Eigen::Vector3d lo = a.min.cwiseMax(b.min);
    const Eigen::Vector3d hi = a.max.cwiseMin(b.max);
    if ((hi.array() <= lo.array()).any()) return 0.0;
    return volume(Box{lo, hi});
}

bool usable(const Observation& o, const Config& cfg) {
    return o.box.min.allFinite() && o.box.max.allFinite() &&
           (o.box.min.array() <= o.box.max.array()).all() && std::isfinite(o.score) &&
           o.score >= cfg.min_score &&
           !(o.kind == Kind::Disappearing && o.seen_in_place > cfg.max_seen_in_place);
}

bool covers(const Cluster& a, double v_ab) {
    return a.volume > 0.0 && v_ab / a.volume > 1.0 - a.observation.score;
}

void add_support(Cluster& a, std::size_t scan, double score) {
    if (a.last_support_scan != scan) {
        a.last_support_scan = scan;
        a.last_support_score = score;
        ++a.supporting_scans;
        a.evidence += score;
    } else if (score > a.last_support_score) {
        a.evidence += score - a.last_support_score;
        a.last_support_score = score;
    }
}

struct Map {
    std::vector<Cluster> clusters;
    std::size_t scans = 0;
    std::vector<std::size_t> retired_now;
};

std::vector<Confirmation> update(Map& map,
                                 std::span<const Observation> observations,
                                 const Config& config) {
    const std::size_t scan = map.scans++;
    map.retired_now.clear();
    if (config.retire_after_scans > 0)
        for (std::size_t i = 0; i < map.clusters.size(); ++i) {
            Cluster& c = map.clusters[i];
            if (c.status == Status::Candidate && !c.retired &&
                scan - c.last_seen_scan > static_cast<std::size_t>(config.retire_after_scans)) {
                c.retired = true;
                map.retired_now.push_back(i);
            }
        }
    const std::size_t first_new = map.clusters.size();
    const Eigen::Vector3d pad = Eigen::Vector3d::Constant(std::max(config.box_padding_m, 0.0));
    for (std::size_t k = 0; k < observations.size(); ++k) {
        const Observation& o = observations[k];
        if (!usable(o, config)) continue;
        Cluster c;
        c.observation = o;
        c.observation.score = std::clamp(o.score, 0.0, 1.0);
        c.evidence = c.observation.score;
        c.padded = Box{o.box.min - pad, o.box.max + pad};
        c.volume = volume(c.padded);
        c.scan = scan;
        c.index_in_scan = k;
        c.last_seen_scan = scan;
        map.clusters.push_back(c);
    }
    auto& cl = map.clusters;
    const std::size_t n = cl.size();
    const auto required = static_cast<std::uint32_t>(std::max(config.n_overlap, 1));
    for (std::size_t j = first_new; j < n; ++j) {
        Cluster& cj = cl[j];
        for (std::size_t i = 0; i < first_new; ++i) {
            Cluster& ci = cl[i];
            if (ci.retired || ci.observation.kind != cj.observation.kind) continue;
            const double v = intersection_volume(ci.padded, cj.padded);
            if (v <= 0.0) continue;
            ci.last_seen_scan = scan;
            if (covers(ci, v)) add_support(ci, scan, cj.observation.score);
            if (covers(cj, v)) add_support(cj, ci.scan, ci.observation.score);
        }
    }
    std::vector<char> confirmed_now(n, 0);
    std::vector<std::size_t> new_support;
    for (std::size_t i = 0; i < n; ++i) {
        if (cl[i].retired || cl[i].status == Status::Support || cl[i].supporting_scans < required ||
            cl[i].evidence < config.evidence_min)
            continue;
        if (cl[i].status == Status::Candidate) confirmed_now[i] = 1;
        cl[i].status = Status::Support;
        new_support.push_back(i);
    }
    if (config.fringe) {
        auto try_fringe = [&](std::size_t k, std::size_t s) {
            Cluster& ck = cl[k];
            if (k == s || ck.retired || ck.status != Status::Candidate) return;
            if (ck.observation.kind != cl[s].observation.kind) return;
            if (covers(ck, intersection_volume(ck.padded, cl[s].padded))) {
                ck.status = Status::Fringe;
                confirmed_now[k] = 1;
            }
        };
        for (const std::size_t s : new_support)
            for (std::size_t k = 0; k < n; ++k) try_fringe(k, s);
        for (std::size_t s = 0; s < n; ++s) {
            if (cl[s].status != Status::Support ||
                std::find(new_support.begin(), new_support.end(), s) != new_support.end())
                continue;
            for (std::size_t k = first_new; k < n; ++k) try_fringe(k, s);
        }
    }
    std::vector<Confirmation> out;
    for (std::size_t i = 0; i < n; ++i)
        if (confirmed_now[i]) out.push_back({i, cl[i].scan, cl[i].index_in_scan, cl[i].status});
    return out;
}

}  // namespace oracle

namespace {

// A stream of scans over a small world so that boxes overlap often: objects seen again with
// jitter, noise boxes, a few huge boxes (the grid's large list), flat ones, unusable ones.
std::vector<std::vector<Observation>> random_stream(std::uint32_t seed, std::size_t scans) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    std::vector<Eigen::Vector3d> objects;
    for (int k = 0; k < 8; ++k) objects.emplace_back(12 * u(rng) - 6, 12 * u(rng) - 6, u(rng));
    std::vector<std::vector<Observation>> out(scans);
    for (auto& scan : out) {
        const int m = static_cast<int>(8 * u(rng));
        for (int k = 0; k < m; ++k) {
            Observation o;
            const double r = u(rng);
            Eigen::Vector3d lo = r < 0.6 ? Eigen::Vector3d(objects[std::size_t(8 * u(rng)) % 8] +
                                                           0.3 * Eigen::Vector3d::Random())
                                         : Eigen::Vector3d(14 * u(rng) - 7, 14 * u(rng) - 7, 0);
            Eigen::Vector3d size(0.2 + 1.5 * u(rng), 0.2 + 1.5 * u(rng), 0.2 + 1.5 * u(rng));
            if (r > 0.97) size *= 12.0;         // more than BoxGrid::kMaxCells cells
            if (u(rng) < 0.05) size.z() = 0.0;  // flat: a volume only when padded
            o.box = {lo, lo + size};
            if (u(rng) < 0.02) std::swap(o.box.min, o.box.max);  // inverted: skipped
            if (u(rng) < 0.01) o.box.min.x() = std::numeric_limits<double>::quiet_NaN();
            const double s = u(rng);
            o.score = s < 0.05 ? 0.0 : s > 0.95 ? 1.0 : s;
            o.kind = u(rng) < 0.6 ? Kind::Appearing : Kind::Disappearing;
            o.seen_in_place = u(rng);
            o.point_count = 10;
            scan.push_back(o);
        }
    }
    return out;
}

void expect_same(const std::vector<Cluster>& got,
                 const std::vector<Cluster>& want,
                 const std::string& where) {
    ASSERT_EQ(got.size(), want.size()) << where;
    for (std::size_t i = 0; i < got.size(); ++i) {
        const Cluster &g = got[i], &w = want[i];
        ASSERT_EQ(g.status, w.status) << where << " cluster " << i;
        ASSERT_EQ(g.supporting_scans, w.supporting_scans) << where << " cluster " << i;
        ASSERT_EQ(g.evidence, w.evidence) << where << " cluster " << i;  // the same sums
        ASSERT_EQ(g.last_support_scan, w.last_support_scan) << where << " cluster " << i;
        ASSERT_EQ(g.retired, w.retired) << where << " cluster " << i;
        ASSERT_EQ(g.last_seen_scan, w.last_seen_scan) << where << " cluster " << i;
    }
}

struct Totals {
    std::size_t confirmations = 0, fringes = 0, retired = 0, clusters = 0;
    std::size_t still_listed = 0;  // retired clusters the grids list at the end
};

// Runs `cfg` (and `later` from scan `switch_at` on) through both and compares after each scan.
void compare(std::uint32_t seed,
             const Config& cfg,
             Totals& totals,
             std::size_t switch_at = 0,
             const Config* later = nullptr,
             std::size_t scans = 60) {
    const auto stream = random_stream(seed, scans);
    ChangeMap map;
    oracle::Map linear;
    for (std::size_t t = 0; t < stream.size(); ++t) {
        const Config& c = later && t >= switch_at ? *later : cfg;
        const auto got = update(map, stream[t], c);
        const auto want = oracle::update(linear, stream[t], c);
        const std::string where = "seed " + std::to_string(seed) + " scan " + std::to_string(t);
        ASSERT_EQ(got.size(), want.size()) << where;
        for (std::size_t k = 0; k < got.size(); ++k) {
            EXPECT_EQ(got[k].cluster, want[k].cluster) << where;
            EXPECT_EQ(got[k].scan, want[k].scan) << where;
            EXPECT_EQ(got[k].index_in_scan, want[k].index_in_scan) << where;
            EXPECT_EQ(got[k].status, want[k].status) << where;
            totals.fringes += got[k].status == Status::Fringe;
        }
        auto retired = map.retired_now;
        std::sort(retired.begin(), retired.end());
        EXPECT_EQ(retired, linear.retired_now) << where;
        expect_same(map.clusters, linear.clusters, where);
        totals.confirmations += got.size();
        totals.retired += retired.size();
    }
    totals.clusters += map.clusters.size();
    totals.still_listed += map.retired_in_grid;
}

}  // namespace

// Every stored box that overlaps a query box with a volume is returned (brute force over all),
// ascending and each once, huge and far-away boxes included.
TEST(BoxGrid, ReturnsEveryOverlappingBoxOnce) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    BoxGrid grid(1.0);
    std::vector<Box> boxes;
    for (std::uint32_t i = 0; i < 3000; ++i) {
        const Eigen::Vector3d lo(30 * u(rng) - 15, 30 * u(rng) - 15, 4 * u(rng) - 2);
        Eigen::Vector3d size(3 * u(rng), 3 * u(rng), 3 * u(rng));
        if (i % 97 == 0) size *= 10.0;  // the large list
        boxes.push_back({lo, lo + size});
        if (i == 1500) boxes.back() = {{1e12, 0, 0}, {1e12 + 1, 1, 1}};  // beyond int32 cells
        grid.insert(i, boxes.back());
    }
    std::vector<std::uint32_t> got;
    std::size_t hits = 0;
    for (int q = 0; q < 300; ++q) {
        const Eigen::Vector3d lo(32 * u(rng) - 16, 32 * u(rng) - 16, 4 * u(rng) - 2);
        Box query{lo, lo + Eigen::Vector3d(2 * u(rng), 2 * u(rng), 2 * u(rng))};
        if (q == 0) query = {{1e12 + 0.5, 0.5, 0.5}, {1e12 + 2, 2, 2}};
        if (q == 1) query = {{-40, -40, -5}, {40, 40, 5}};  // over kMaxCells cells
        grid.query(query, got);
        ASSERT_TRUE(std::is_sorted(got.begin(), got.end()));
        ASSERT_EQ(std::adjacent_find(got.begin(), got.end()), got.end());
        for (std::uint32_t i = 0; i < boxes.size(); ++i) {
            if (overlap_ratio(boxes[i], query) <= 0.0) continue;
            ++hits;
            EXPECT_TRUE(std::binary_search(got.begin(), got.end(), i))
                << "query " << q << " box " << i;
        }
    }
    EXPECT_GT(hits, 300u);
}

TEST(ChangeMapIndex, MatchesTheLinearScanOnRandomStreams) {
    Totals totals;
    for (const std::uint32_t seed : {11u, 12u, 13u, 14u, 15u, 16u}) {
        for (const int n_overlap : {1, 2, 3}) {
            Config cfg;
            cfg.n_overlap = n_overlap;
            compare(seed, cfg, totals);
        }
        Config bare;  // no padding: flat boxes have no volume; no fringes; evidence; presence
        bare.box_padding_m = 0.0;
        bare.fringe = false;
        bare.evidence_min = 1.6;
        bare.max_seen_in_place = 0.5;
        bare.min_score = 0.1;
        compare(seed, bare, totals);
    }
    // The streams exercise every path.
    EXPECT_GT(totals.confirmations, 100u);
    EXPECT_GT(totals.fringes, 10u);
}

// n_overlap lowered and an evidence minimum dropped halfway: clusters that now pass the rule
// without a new support are confirmed at once, as the linear scan confirms them.
TEST(ChangeMapIndex, MatchesTheLinearScanWhenTheRuleChanges) {
    Totals totals;
    for (const std::uint32_t seed : {21u, 22u, 23u}) {
        Config strict;
        strict.n_overlap = 4;
        strict.evidence_min = 3.0;
        Config loose;
        loose.n_overlap = 1;
        compare(seed, strict, totals, 30, &loose);
    }
    EXPECT_GT(totals.confirmations, 10u);
}

// Retiring against the scan over all clusters: the same clusters retired at the same scans and
// the same confirmations; a window longer than the sortie changes nothing.
TEST(ChangeMapIndex, RetiringMatchesAScanOverAllClusters) {
    Totals totals;
    for (const std::uint32_t seed : {31u, 32u, 33u, 34u})
        for (const int window : {1, 3, 10}) {
            Config cfg;
            cfg.retire_after_scans = window;
            compare(seed, cfg, totals);
        }
    EXPECT_GT(totals.retired, 100u);
    EXPECT_GT(totals.confirmations, 50u);
    // Long enough for the grids to be rebuilt without the retired clusters (over 1024 of them).
    Config cfg;
    cfg.retire_after_scans = 1;
    Totals long_run;
    compare(36, cfg, long_run, 0, nullptr, 2000);
    EXPECT_GT(long_run.retired, 2048u);
    EXPECT_LT(long_run.still_listed, long_run.retired);  // so they were rebuilt

    const auto stream = random_stream(35, 60);
    Config off, long_window;
    long_window.retire_after_scans = 61;
    ChangeMap a, b;
    for (const auto& scan : stream) {
        const auto x = update(a, scan, off), y = update(b, scan, long_window);
        ASSERT_EQ(x.size(), y.size());
        for (std::size_t k = 0; k < x.size(); ++k) EXPECT_EQ(x[k].cluster, y[k].cluster);
        EXPECT_TRUE(b.retired_now.empty());
    }
}

TEST(ChangeMapIndex, ValidateNamesABadRetiringWindow) {
    Config bad;
    bad.retire_after_scans = -1;
    EXPECT_EQ(validate(bad), "change_map: retire_after_scans must be >= 0");
}
