// occupancy's cluster classification: the features against brute force and closed form, the
// threshold rules, the XGBoost random forest (recovers a separable rule, saves and loads back
// bit-identically, rejects missing and corrupt files), and mapped-object scoring.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <numbers>
#include <random>

#include "mapdiff/eval/curves.hpp"
#include "mapdiff/eval/object_match.hpp"
#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_clusters.hpp"
#include "mapdiff/methods/occupancy_features.hpp"
#include "mapdiff/methods/occupancy_forest.hpp"
#include "mapdiff/methods/registry.hpp"

using namespace mapdiff;
using namespace mapdiff::occupancy;
namespace fs = std::filesystem;

namespace {

std::size_t feature(std::string_view name) {
    const auto it = std::find(kFeatureNames.begin(), kFeatureNames.end(), name);
    EXPECT_NE(it, kFeatureNames.end()) << name;
    return static_cast<std::size_t>(it - kFeatureNames.begin());
}

fs::path temp(const std::string& name) {
    return fs::temp_directory_path() / ("mapdiff_test_" + std::to_string(::getpid()) + "_" + name);
}

}  // namespace

TEST(OccupancyFeatures, NamesAreUniqueAndComplete) {
    std::vector<std::string_view> names(kFeatureNames.begin(), kFeatureNames.end());
    std::sort(names.begin(), names.end());
    EXPECT_EQ(std::unique(names.begin(), names.end()), names.end());
    for (auto n : kFeatureNames) EXPECT_FALSE(n.empty());
}

TEST(OccupancyFeatures, DistanceStatisticsMatchBruteForce) {
    std::mt19937 rng(5);
    std::uniform_real_distribution<float> d(16.0f, 400.0f);
    std::vector<Eigen::Vector3f> p;
    std::vector<float> d2;
    for (int i = 0; i < 101; ++i) {
        p.emplace_back(float(i) * 0.01f, 0.0f, 0.0f);
        d2.push_back(d(rng));
    }
    const auto f = cluster_features(p, d2, Eigen::Vector3f::Zero(), true);
    std::vector<float> s = d2;
    std::sort(s.begin(), s.end());
    double mean = 0;
    for (float x : s) mean += x;
    mean /= s.size();
    EXPECT_FLOAT_EQ(f[feature("d2_min")], s.front());
    EXPECT_FLOAT_EQ(f[feature("d2_max")], s.back());
    EXPECT_FLOAT_EQ(f[feature("d2_median")], s[50]);  // 101 values: the middle one
    EXPECT_NEAR(f[feature("d2_mean")], mean, 1e-3 * mean);
    EXPECT_FLOAT_EQ(f[feature("d2_p10")], s[10]);
    EXPECT_FLOAT_EQ(f[feature("d2_p90")], s[90]);
    EXPECT_FLOAT_EQ(f[feature("appearing")], 1.0f);
    EXPECT_NEAR(f[feature("log_count")], std::log1p(101.0), 1e-5);
}

TEST(OccupancyFeatures, HistogramPeakIsTheFullestBin) {
    // 60 members at D^2 = 100 (log10 2: bin 2 of [1, 5] in 10 bins, centre 10^2), 40 at 10^4.
    std::vector<Eigen::Vector3f> p(100, Eigen::Vector3f(1, 0, 0));
    std::vector<float> d2(100, 100.0f);
    std::fill(d2.begin() + 60, d2.end(), 10000.0f);
    const auto f = cluster_features(p, d2, Eigen::Vector3f::Zero(), false);
    EXPECT_NEAR(f[feature("hist_peak_d2")], 100.0f, 1e-2f);
    EXPECT_NEAR(f[feature("hist_peak_frac")], 0.6f, 1e-6f);
    EXPECT_FLOAT_EQ(f[feature("appearing")], 0.0f);
}

TEST(OccupancyFeatures, ShapeAndSphericalFeaturesInClosedForm) {
    // A line along x from (2, 0, 1) to (4, 0, 1), sensor at the origin.
    std::vector<Eigen::Vector3f> line;
    std::vector<float> d2;
    for (int i = 0; i <= 200; ++i) {
        line.emplace_back(2.0f + 0.01f * float(i), 0.0f, 1.0f);
        d2.push_back(50.0f);
    }
    const auto f = cluster_features(line, d2, Eigen::Vector3f::Zero(), true);
    EXPECT_NEAR(f[feature("extent_x")], 2.0f, 1e-5f);
    EXPECT_NEAR(f[feature("extent_y")], 0.0f, 1e-6f);
    EXPECT_NEAR(f[feature("var_z")], 0.0f, 1e-9f);
    EXPECT_NEAR(f[feature("linearity")], 1.0f, 1e-4f);
    EXPECT_NEAR(f[feature("eig1")], 1.0f, 1e-4f);
    EXPECT_NEAR(f[feature("height")], 1.0f, 1e-5f);
    EXPECT_NEAR(f[feature("azimuth_span")], 0.0f, 1e-6f);
    // Ranges sqrt(x^2 + 1) for x uniform in [2, 4]: brute force.
    double rm = 0, rv = 0;
    for (const auto& q : line) rm += q.norm();
    rm /= double(line.size());
    for (const auto& q : line) rv += (q.norm() - rm) * (q.norm() - rm);
    rv /= double(line.size());
    EXPECT_NEAR(f[feature("range_mean")], rm, 1e-4);
    EXPECT_NEAR(f[feature("range_var")], rv, 1e-4);
    EXPECT_NEAR(f[feature("range_min")], std::sqrt(5.0), 1e-5);
    EXPECT_NEAR(f[feature("elevation_span")], std::atan2(1.0, 2.0) - std::atan2(1.0, 4.0), 1e-5);

    // A level square: planar, normal vertical. Across the azimuth seam (x < 0, y = +-): narrow.
    std::vector<Eigen::Vector3f> sq;
    for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j) sq.emplace_back(-5.0f + 0.02f * i, -0.2f + 0.02f * j, 0.0f);
    const auto g =
        cluster_features(sq, std::vector<float>(sq.size(), 30.0f), Eigen::Vector3f::Zero(), true);
    EXPECT_NEAR(g[feature("normal_z")], 1.0f, 1e-4f);
    EXPECT_NEAR(g[feature("planarity")], 1.0f, 1e-3f);
    EXPECT_LT(g[feature("azimuth_span")], 0.1f);
}

TEST(OccupancyClassify, ThresholdRulesUseTheirStatistic) {
    Cluster c;
    c.features.assign(kFeatureCount, 0.0f);
    c.features[feature("d2_min")] = 20;
    c.features[feature("d2_median")] = 60;
    c.features[feature("d2_max")] = 300;
    for (auto [rule, dynamic] : {std::pair{Rule::Min, false}, std::pair{Rule::Median, false},
                                 std::pair{Rule::Max, true}}) {
        std::vector<Cluster> v{c};
        ASSERT_TRUE(classify(v, rule, 100.0, nullptr).ok());
        EXPECT_EQ(v[0].dynamic, dynamic);
        EXPECT_EQ(v[0].score > 0.5f, dynamic);
    }
    std::vector<Cluster> v{c};
    ASSERT_TRUE(classify(v, Rule::Median, 50.0, nullptr).ok());
    EXPECT_TRUE(v[0].dynamic);
    EXPECT_NEAR(v[0].score, 60.0 / 110.0, 1e-6);
    EXPECT_FALSE(classify(v, Rule::Forest, 50.0, nullptr).ok());  // no model
    EXPECT_FALSE(parse_rule("mean").ok());
}

TEST(OccupancyForest, RecoversASeparableRuleAndRoundTrips) {
    // Label: d2_median > 80 and vertical variance < 0.05, the other features noise.
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    auto make = [&](std::size_t rows, std::vector<float>& x, std::vector<float>& y) {
        for (std::size_t r = 0; r < rows; ++r) {
            std::vector<float> f(kFeatureCount);
            for (float& v : f) v = u(rng);
            f[feature("d2_median")] = 16 + 150 * u(rng);
            f[feature("var_z")] = 0.1f * u(rng);
            y.push_back(f[feature("d2_median")] > 80 && f[feature("var_z")] < 0.05f);
            x.insert(x.end(), f.begin(), f.end());
        }
    };
    std::vector<float> xt, yt, xs, ys;
    make(1500, xt, yt);
    make(500, xs, ys);
    std::vector<std::string> names(kFeatureNames.begin(), kFeatureNames.end());
    ForestConfig cfg;
    cfg.trees = 50;
    auto forest = Forest::train(xt, kFeatureCount, yt, names, cfg);
    ASSERT_TRUE(forest.ok()) << forest.error().message;
    auto p = forest->predict(xs, kFeatureCount);
    ASSERT_TRUE(p.ok()) << p.error().message;
    ASSERT_EQ(p->size(), ys.size());
    for (float s : *p) EXPECT_TRUE(s >= 0 && s <= 1);
    std::vector<std::uint8_t> truth(ys.begin(), ys.end());
    auto auc = roc_auc(*p, truth);
    ASSERT_TRUE(auc.ok());
    EXPECT_GT(*auc, 0.99);

    // The same seed gives the same forest.
    auto again = Forest::train(xt, kFeatureCount, yt, names, cfg);
    ASSERT_TRUE(again.ok());
    EXPECT_EQ(*again->predict(xs, kFeatureCount), *p);

    EXPECT_EQ(forest->evidence_min, 0.0);  // the paper's rule unless chosen
    forest->threshold = 0.37;
    forest->evidence_min = 1.5;
    forest->trained_with = "k=4 threshold=16";
    const fs::path file = temp("forest.json");
    ASSERT_TRUE(forest->save(file).ok());
    auto loaded = Forest::load(file);
    ASSERT_TRUE(loaded.ok()) << loaded.error().message;
    EXPECT_EQ(loaded->feature_names(), names);
    EXPECT_NEAR(loaded->threshold, 0.37, 1e-9);
    EXPECT_EQ(loaded->evidence_min, 1.5);
    EXPECT_EQ(loaded->trained_with, "k=4 threshold=16");
    EXPECT_EQ(forest_settings_differ(*loaded, "f", "k=4 threshold=16"), "");
    EXPECT_EQ(forest_settings_differ(*loaded, "f", "k=8 threshold=16"),
              "forest model f: trained with k=4 (now k=8); set them the same, or train a forest "
              "for these settings (mapdiff train)");
    loaded->trained_with.clear();  // a file from before the settings were recorded
    EXPECT_EQ(forest_settings_differ(*loaded, "f", "k=8 threshold=16"), "");
    auto q = loaded->predict(xs, kFeatureCount);
    ASSERT_TRUE(q.ok());
    EXPECT_EQ(*q, *p);  // bit for bit
    EXPECT_FALSE(loaded->predict(xs, kFeatureCount - 1).ok());

    // A file from before the evidence minimum was saved loads with 0 (the paper's rule); a value
    // that is not a number >= 0 is an error naming the file.
    std::string text;
    {
        std::ifstream in(file);
        text.assign(std::istreambuf_iterator<char>(in), {});
    }
    const std::string saved = R"("mapdiff_evidence":"1.5",)";
    const auto at = text.find(saved);
    ASSERT_NE(at, std::string::npos);
    auto write = [&](const std::string& replacement) {
        std::string t = text;
        t.replace(at, saved.size(), replacement);
        std::ofstream(file) << t;
    };
    write("");
    auto older = Forest::load(file);
    ASSERT_TRUE(older.ok()) << older.error().message;
    EXPECT_EQ(older->evidence_min, 0.0);
    EXPECT_NEAR(older->threshold, 0.37, 1e-9);
    write(R"("mapdiff_evidence":"-2",)");
    auto bad = Forest::load(file);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().message,
              "forest model " + file.string() + ": mapdiff_evidence is not a number >= 0");
    fs::remove(file);
}

// Sample weights: at one point in feature space 10 rows say dynamic and 90 static. Unweighted the
// forest scores it low; weighing the dynamic rows 9 each (as many as the static ones) lifts the
// score to about even; weights of 0 drop them. Bad weights are errors.
TEST(OccupancyForest, SampleWeightsShiftTheScore) {
    std::vector<float> x, y;
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    for (int r = 0; r < 400; ++r) {  // elsewhere: a separable rule, so the trees have splits
        std::vector<float> f(kFeatureCount, 0.0f);
        f[feature("d2_median")] = 200 + 100 * u(rng);
        f[feature("var_z")] = u(rng);
        y.push_back(f[feature("var_z")] > 0.5f);
        x.insert(x.end(), f.begin(), f.end());
    }
    for (int r = 0; r < 100; ++r) {
        std::vector<float> f(kFeatureCount, 0.0f);
        f[feature("d2_median")] = 20;
        y.push_back(r < 10);
        x.insert(x.end(), f.begin(), f.end());
    }
    std::vector<float> probe(kFeatureCount, 0.0f);
    probe[feature("d2_median")] = 20;
    std::vector<std::string> names(kFeatureNames.begin(), kFeatureNames.end());
    ForestConfig cfg;
    cfg.trees = 20;
    auto score = [&](const std::vector<float>& w) {
        auto f = Forest::train(x, kFeatureCount, y, names, cfg, w);
        EXPECT_TRUE(f.ok()) << f.error().message;
        return f.ok() ? (*f->predict(probe, kFeatureCount))[0] : -1.0f;
    };
    std::vector<float> heavy(y.size(), 1.0f), none(y.size(), 1.0f);
    for (std::size_t r = 400; r < 410; ++r) heavy[r] = 9.0f, none[r] = 0.0f;
    const float plain = score({}), lifted = score(heavy), dropped = score(none);
    EXPECT_LT(plain, 0.3f);
    EXPECT_GT(lifted, 0.4f);
    EXPECT_LT(lifted, 0.6f);
    EXPECT_LT(dropped, plain);
    EXPECT_EQ(score(std::vector<float>(y.size(), 1.0f)), plain);  // all 1 is no weighting

    std::vector<float> negative(y.size(), 1.0f);
    negative[3] = -1.0f;
    auto bad = Forest::train(x, kFeatureCount, y, names, cfg, negative);
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().message, "forest: sample weights must be finite and >= 0");
    auto short_w = Forest::train(x, kFeatureCount, y, names, cfg, std::vector<float>(3, 1.0f));
    ASSERT_FALSE(short_w.ok());
    EXPECT_EQ(short_w.error().message, "forest: one weight per feature row needed");
}

TEST(OccupancyForest, MissingOrCorruptModelFilesAreClearErrors) {
    const fs::path missing = temp("no_such_model.json");
    auto a = Forest::load(missing);
    ASSERT_FALSE(a.ok());
    EXPECT_NE(a.error().message.find(missing.string()), std::string::npos) << a.error().message;
    EXPECT_NE(a.error().message.find("cannot open"), std::string::npos);

    const fs::path corrupt = temp("corrupt_model.json");
    std::ofstream(corrupt) << "{\"learner\": [1, 2";
    auto b = Forest::load(corrupt);
    ASSERT_FALSE(b.ok());
    EXPECT_NE(b.error().message.find(corrupt.string()), std::string::npos) << b.error().message;

    std::ofstream(corrupt, std::ios::trunc);  // empty
    auto c = Forest::load(corrupt);
    ASSERT_FALSE(c.ok());
    EXPECT_NE(c.error().message.find("empty"), std::string::npos) << c.error().message;
    fs::remove(corrupt);
}

// classifier=forest loads the shipped model when the detector's model is built; a missing
// forest_model fails the build with its name.
TEST(OccupancyForest, DetectorLoadsTheShippedModelAndNamesAMissingOne) {
    PointCloud floor;
    for (int i = 0; i < 40; ++i)
        for (int j = 0; j < 40; ++j) floor.points.emplace_back(0.05f * i, 0.05f * j, 0.0f);
    floor.width = static_cast<std::uint32_t>(floor.size());
    // The shipped forest was trained with the plant scanner's angular noise and says so: with
    // those settings it loads, with the defaults (1 deg) it is an error naming both values.
    auto shipped = make_detector("occupancy", {{"classifier", "forest"},
                                               {"reference_origin", "1 1 1"},
                                               {"sigma_azimuth_deg", "0.25"},
                                               {"sigma_elevation_deg", "0.25"}});
    ASSERT_TRUE(shipped.ok()) << shipped.error().message;
    auto model = (*shipped)->build(floor, {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    auto defaults =
        make_detector("occupancy", {{"classifier", "forest"}, {"reference_origin", "1 1 1"}});
    ASSERT_TRUE(defaults.ok());
    auto refused = (*defaults)->build(floor, {});
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find(
                  "trained with sigma_azimuth_deg=0.25 sigma_elevation_deg=0.25 (now "
                  "sigma_azimuth_deg=1 sigma_elevation_deg=1)"),
              std::string::npos)
        << refused.error().message;
    EXPECT_EQ(refused.error().message.find('\n'), std::string::npos);
    const fs::path missing = temp("missing_forest.json");
    auto other = make_detector("occupancy", {{"classifier", "forest"},
                                             {"reference_origin", "1 1 1"},
                                             {"forest_model", missing.string()}});
    ASSERT_TRUE(other.ok());
    auto failed = (*other)->build(floor, {});
    ASSERT_FALSE(failed.ok());
    EXPECT_NE(failed.error().message.find(missing.string()), std::string::npos)
        << failed.error().message;
}

TEST(ObjectMatch, MergesTouchingClustersAndCountsBothDirections) {
    using eval::ObjectBox;
    // A box with `members` members, `on` of them on true change `id`.
    auto box = [](double x0, double x1, bool appearing, int id = 0, std::size_t members = 0,
                  std::size_t on = 0) {
        ObjectBox b;
        b.box = Eigen::AlignedBox3d(Eigen::Vector3d(x0, 0, 0), Eigen::Vector3d(x1, 1, 1));
        b.appearing = appearing;
        b.id = id;
        b.members = members;
        if (on) b.on_change = {{id, on}};
        return b;
    };
    // Two pieces of one appearing object (id 1), one gone object (id 2), one false alarm far
    // away.
    std::vector<ObjectBox> confirmed{box(0, 0.5, true, 1, 10, 9), box(0.55, 1, true, 1, 10, 8),
                                     box(5, 6, false, 2, 4, 4), box(20, 21, true, 0, 7)};
    const auto mapped = eval::merge_boxes(confirmed, 0.05);
    ASSERT_EQ(mapped.size(), 3u);
    EXPECT_EQ(mapped[0].members, 20u);  // the two pieces' counts add up
    ASSERT_EQ(mapped[0].on_change.size(), 1u);
    EXPECT_EQ(mapped[0].on_change[0].second, 17u);
    std::vector<ObjectBox> truth{box(0, 1, true, 1), box(5, 6, false, 2), box(5, 6, true, 2),
                                 box(10, 11, false, 3)};
    truth[3].seen_in = 1;  // seen once only
    for (std::size_t k = 0; k < 3; ++k) truth[k].seen_in = 5;
    for (const auto& all :
         {eval::score_objects(mapped, truth), eval::score_objects_by_box(mapped, truth, 0.05)}) {
        EXPECT_EQ(all.mapped, 3u);
        EXPECT_EQ(all.mapped_correct, 2u);
        EXPECT_EQ(all.truth, 4u);
        EXPECT_EQ(all.truth_found, 2u);  // the appearing one at 5..6 has no appearing cluster
        EXPECT_EQ(all.found_appearing, 1u);
        EXPECT_EQ(all.found_disappearing, 1u);
        EXPECT_NEAR(all.precision(), 2.0 / 3.0, 1e-12);
    }
    const auto seen = eval::score_objects(mapped, truth, 3);
    EXPECT_EQ(seen.truth, 3u);
    EXPECT_NEAR(seen.recall(), 2.0 / 3.0, 1e-12);
}

TEST(ObjectMatch, OneLargeObjectFindsAtMostTheChangeItMostlyLiesOn) {
    using eval::ObjectBox;
    // Ten true appearing changes along x, 1 m apart, and one mapped object spanning all of them
    // (a wall, say) with 1000 members, of which a few lie on each change.
    std::vector<ObjectBox> truth;
    for (int k = 0; k < 10; ++k) {
        ObjectBox t;
        t.box =
            Eigen::AlignedBox3d(Eigen::Vector3d(2.0 * k, 0, 0), Eigen::Vector3d(2.0 * k + 1, 1, 1));
        t.id = k + 1;
        t.seen_in = 5;
        truth.push_back(t);
    }
    ObjectBox wall;
    wall.box = Eigen::AlignedBox3d(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(20, 1, 1));
    wall.members = 1000;
    for (int k = 0; k < 10; ++k) wall.on_change.emplace_back(k + 1, k == 3 ? 30 : 5);
    // The box rule counts ten finds from one object; by members it finds none (75 of 1000 on
    // changes).
    const std::vector<ObjectBox> mapped{wall};
    const auto by_box = eval::score_objects_by_box(mapped, truth, 0.1);
    EXPECT_EQ(by_box.mapped_correct, 1u);
    EXPECT_EQ(by_box.truth_found, 10u);
    const auto by_members = eval::score_objects(mapped, truth);
    EXPECT_EQ(by_members.mapped_correct, 0u);
    EXPECT_EQ(by_members.truth_found, 0u);
    // Mostly on changes (600 of 1000, most on change 4): correct, and one find, change 4's.
    wall.on_change = {{4, 400}, {5, 150}, {6, 50}};
    const std::vector<ObjectBox> mostly{wall};
    const auto m = eval::score_objects(mostly, truth);
    EXPECT_EQ(m.mapped_correct, 1u);
    EXPECT_EQ(m.truth_found, 1u);
    // Exactly half is not more than half.
    wall.on_change = {{4, 500}};
    const std::vector<ObjectBox> half{wall};
    EXPECT_EQ(eval::score_objects(half, truth).mapped_correct, 0u);
    // Members on a change of the other kind do not count.
    wall.on_change = {{4, 900}};
    wall.appearing = false;
    const std::vector<ObjectBox> gone{wall};
    EXPECT_EQ(eval::score_objects(gone, truth).truth_found, 0u);
}
