// The eval layer against hand-computed answers and, for the sweeps, a brute-force oracle.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "mapdiff/eval/curves.hpp"
#include "mapdiff/eval/metrics.hpp"

namespace mapdiff {
namespace {

using Labels = std::vector<std::uint8_t>;

// Builds prediction/truth label vectors holding the given confusion counts.
void append(Labels& pred, Labels& truth, std::uint64_t n, std::uint8_t p, std::uint8_t t) {
    pred.insert(pred.end(), n, p);
    truth.insert(truth.end(), n, t);
}

Confusion counts(std::uint64_t tp, std::uint64_t fp, std::uint64_t fn, std::uint64_t tn) {
    return Confusion{tp, fp, fn, tn};
}

TEST(Confusion, CountsEachCellAndAnyNonzeroIsChanged) {
    Labels pred, truth;
    append(pred, truth, 3, 1, 1);    // tp
    append(pred, truth, 2, 7, 0);    // fp: 7 is nonzero, so changed
    append(pred, truth, 4, 0, 255);  // fn
    append(pred, truth, 5, 0, 0);    // tn
    auto c = confusion(pred, truth);
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(*c, counts(3, 2, 4, 5));
    EXPECT_EQ(c->total(), 14u);
}

TEST(Confusion, SizeMismatchIsAnError) {
    const Labels pred(3, 1), truth(4, 0);
    auto c = confusion(pred, truth);
    ASSERT_FALSE(c.ok());
    EXPECT_NE(c.error().message.find("3"), std::string::npos);
    EXPECT_NE(c.error().message.find("4"), std::string::npos);
    const Labels valid(2, 1);
    EXPECT_FALSE(confusion(truth, truth, valid).ok());
}

TEST(Confusion, MaskSkipsInvalidEntries) {
    const Labels pred = {1, 1, 0, 0, 1};
    const Labels truth = {1, 0, 1, 0, 1};
    const Labels valid = {1, 0, 0, 1, 1};  // drops the fp and the fn
    auto c = confusion(pred, truth, valid);
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(*c, counts(2, 0, 0, 1));
    auto all = confusion(pred, truth, {});  // empty mask: all valid
    ASSERT_TRUE(all.ok());
    EXPECT_EQ(*all, counts(2, 1, 1, 1));
}

TEST(Metrics, HandComputedCase) {
    // tp=20 fp=5 fn=10 tn=65, n=100.
    const Metrics m = metrics(counts(20, 5, 10, 65));
    EXPECT_DOUBLE_EQ(m.precision, 0.8);     // 20/25
    EXPECT_DOUBLE_EQ(m.recall, 2.0 / 3.0);  // 20/30
    EXPECT_DOUBLE_EQ(m.f1, 40.0 / 55.0);    // 2*20/(40+5+10) = 8/11
    EXPECT_DOUBLE_EQ(m.iou, 20.0 / 35.0);   // 20/(20+5+10) = 4/7
    EXPECT_DOUBLE_EQ(m.accuracy, 0.85);     // (20+65)/100
    // po = 0.85; predicted changed 25%, truly changed 30%:
    // pe = 0.25*0.30 + 0.75*0.70 = 0.075 + 0.525 = 0.6; kappa = (0.85-0.6)/(1-0.6) = 0.625.
    EXPECT_DOUBLE_EQ(m.kappa, 0.625);
    EXPECT_DOUBLE_EQ(m.sa, 65.0 / 70.0);  // tn/(tn+fp) = 13/14
    EXPECT_DOUBLE_EQ(m.da, 2.0 / 3.0);    // tp/(tp+fn)
    // aa = sqrt(13/14 * 2/3) = sqrt(13/21)
    EXPECT_DOUBLE_EQ(m.aa, std::sqrt(13.0 / 21.0));
    // ha = 2*(13/14)(2/3) / (13/14 + 2/3) = (26/21) / (67/42) = 52/67
    EXPECT_DOUBLE_EQ(m.ha, 52.0 / 67.0);
    EXPECT_EQ(m.tp, 20u);
    EXPECT_EQ(m.fp, 5u);
    EXPECT_EQ(m.fn, 10u);
    EXPECT_EQ(m.tn, 65u);
}

TEST(Metrics, SecondHandComputedKappa) {
    // tp=45 fp=15 fn=25 tn=15, n=100: po = 0.60. Predicted changed 60%, truly changed 70%:
    // pe = 0.6*0.7 + 0.4*0.3 = 0.42 + 0.12 = 0.54; kappa = 0.06/0.46 = 3/23.
    const Metrics m = metrics(counts(45, 15, 25, 15));
    EXPECT_NEAR(m.kappa, 3.0 / 23.0, 1e-15);
    // Worse than chance: tp=0 fp=50 fn=50 tn=0: po = 0, pe = 0.5*0.5+0.5*0.5 = 0.5, kappa = -1.
    EXPECT_DOUBLE_EQ(metrics(counts(0, 50, 50, 0)).kappa, -1.0);
}

TEST(Metrics, PerfectPredictionScoresOne) {
    const Metrics m = metrics(counts(30, 0, 0, 70));
    for (double v :
         {m.precision, m.recall, m.f1, m.iou, m.accuracy, m.kappa, m.sa, m.da, m.aa, m.ha})
        EXPECT_DOUBLE_EQ(v, 1.0);
}

TEST(Metrics, IndependentRandomPredictionHasKappaNearZero) {
    // Prediction and truth drawn independently (fixed seed): agreement is all chance.
    std::mt19937_64 rng(12345);
    std::bernoulli_distribution p_pred(0.3), p_truth(0.2);
    Labels pred(200000), truth(200000);
    for (std::size_t i = 0; i < pred.size(); ++i) {
        pred[i] = p_pred(rng);
        truth[i] = p_truth(rng);
    }
    auto c = confusion(pred, truth);
    ASSERT_TRUE(c.ok());
    const Metrics m = metrics(*c);
    EXPECT_NEAR(m.kappa, 0.0, 0.01);
    // Yet accuracy is far from 0: kappa is what removes the chance agreement.
    EXPECT_GT(m.accuracy, 0.6);
}

TEST(Metrics, NothingChangedInTruthOrPrediction) {
    // All negative, all predicted negative: pe = 1, so kappa is 0/0.
    const Metrics m = metrics(counts(0, 0, 0, 100));
    EXPECT_TRUE(std::isnan(m.precision));  // nothing predicted
    EXPECT_TRUE(std::isnan(m.recall));     // nothing truly changed
    EXPECT_TRUE(std::isnan(m.f1));         // tp+fp+fn == 0
    EXPECT_TRUE(std::isnan(m.iou));
    EXPECT_TRUE(std::isnan(m.kappa));
    EXPECT_DOUBLE_EQ(m.accuracy, 1.0);
    EXPECT_DOUBLE_EQ(m.sa, 1.0);
    EXPECT_TRUE(std::isnan(m.da));
    EXPECT_TRUE(std::isnan(m.aa));
    EXPECT_TRUE(std::isnan(m.ha));
}

TEST(Metrics, AllNegativeTruthWithFalseAlarms) {
    // tp=0 fp=10 fn=0 tn=90: precision 0/10 = 0, recall 0/0.
    const Metrics m = metrics(counts(0, 10, 0, 90));
    EXPECT_DOUBLE_EQ(m.precision, 0.0);
    EXPECT_TRUE(std::isnan(m.recall));
    EXPECT_DOUBLE_EQ(m.f1, 0.0);   // 0/(0+10+0): count form defined
    EXPECT_DOUBLE_EQ(m.iou, 0.0);  // 0/10
    // pe = 0.1*0 + 0.9*1 = 0.9, po = 0.9: kappa = 0/0.1 = 0.
    EXPECT_DOUBLE_EQ(m.kappa, 0.0);
    EXPECT_DOUBLE_EQ(m.sa, 0.9);
    EXPECT_TRUE(std::isnan(m.da));
    EXPECT_TRUE(std::isnan(m.ha));
}

TEST(Metrics, NothingPredicted) {
    // tp=0 fp=0 fn=10 tn=90: precision 0/0; recall 0; f1 = 0/(0+0+10) = 0.
    const Metrics m = metrics(counts(0, 0, 10, 90));
    EXPECT_TRUE(std::isnan(m.precision));
    EXPECT_DOUBLE_EQ(m.recall, 0.0);
    EXPECT_DOUBLE_EQ(m.f1, 0.0);
    EXPECT_DOUBLE_EQ(m.sa, 1.0);
    EXPECT_DOUBLE_EQ(m.aa, 0.0);  // sqrt(1*0)
    EXPECT_DOUBLE_EQ(m.ha, 0.0);  // 0/1
}

TEST(Metrics, BothAccuraciesZeroGiveHarmonicZero) {
    // Everything wrong: sa = 0/50, da = 0/50; ha's limit 0 (the F1 convention).
    const Metrics m = metrics(counts(0, 50, 50, 0));
    EXPECT_DOUBLE_EQ(m.sa, 0.0);
    EXPECT_DOUBLE_EQ(m.da, 0.0);
    EXPECT_DOUBLE_EQ(m.aa, 0.0);
    EXPECT_DOUBLE_EQ(m.ha, 0.0);
}

TEST(Metrics, AllPositiveBothSidesAndEmpty) {
    const Metrics all_pos = metrics(counts(10, 0, 0, 0));  // pe = 1
    EXPECT_TRUE(std::isnan(all_pos.kappa));
    EXPECT_TRUE(std::isnan(all_pos.sa));
    EXPECT_DOUBLE_EQ(all_pos.precision, 1.0);
    const Metrics empty = metrics(Confusion{});
    EXPECT_TRUE(std::isnan(empty.accuracy));
    EXPECT_TRUE(std::isnan(empty.kappa));
}

TEST(Metrics, TableHasStableNamesAndOrder) {
    const Metrics m = metrics(counts(20, 5, 10, 65));
    const auto table = metrics_table(m);
    const std::vector<std::string> names = {"kappa",    "precision", "recall", "f1", "iou",
                                            "accuracy", "sa",        "da",     "aa", "ha",
                                            "tp",       "fp",        "fn",     "tn"};
    ASSERT_EQ(table.size(), names.size());
    for (std::size_t i = 0; i < names.size(); ++i) EXPECT_EQ(table[i].first, names[i]);
    EXPECT_DOUBLE_EQ(table[0].second, 0.625);
    EXPECT_DOUBLE_EQ(table[13].second, 65.0);
}

TEST(DetectionRate, AnyChangedPointFindsTheObject) {
    // Object 2: one of three points predicted; object 5: none; object 0: all; -1: background.
    const std::vector<std::int32_t> ids = {2, 2, -1, 5, 2, 0, 5, -1};
    const Labels pred = {0, 1, 1, 0, 0, 1, 0, 1};
    auto r = detection_rate(ids, pred);
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->objects.size(), 3u);
    EXPECT_EQ(r->objects[0].id, 0);
    EXPECT_TRUE(r->objects[0].detected);
    EXPECT_EQ(r->objects[1].id, 2);
    EXPECT_EQ(r->objects[1].points, 3u);
    EXPECT_EQ(r->objects[1].changed_points, 1u);
    EXPECT_TRUE(r->objects[1].detected);
    EXPECT_EQ(r->objects[2].id, 5);
    EXPECT_FALSE(r->objects[2].detected);
    EXPECT_EQ(r->detected, 2u);
    EXPECT_DOUBLE_EQ(r->rate, 2.0 / 3.0);
}

TEST(DetectionRate, NoObjectsAndMismatch) {
    const std::vector<std::int32_t> ids = {-1, -3};
    auto r = detection_rate(ids, Labels{1, 1});
    ASSERT_TRUE(r.ok());
    EXPECT_TRUE(r->objects.empty());
    EXPECT_TRUE(std::isnan(r->rate));
    EXPECT_FALSE(detection_rate(ids, Labels{1}).ok());
}

// ---- sweeps ----

// The oracle: for one threshold, count directly over every point (O(n) per threshold).
CurvePoint brute_point(const std::vector<float>& s, const Labels& t, const Labels& v, float thr) {
    double tp = 0, fp = 0, pos = 0, neg = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
        if (std::isnan(s[i]) || v[i] == 0) continue;
        (t[i] ? pos : neg) += 1;
        if (s[i] >= thr) (t[i] ? tp : fp) += 1;
    }
    return {thr, tp / (tp + fp), tp / pos, fp / neg, tp / pos};
}

struct RandomData {
    std::vector<float> scores;
    Labels truth, valid;
};

// Scores on a coarse grid so that many ties occur; a few NaN and masked entries.
RandomData random_data(std::size_t n, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> grid(0, 40);
    std::bernoulli_distribution changed(0.35), nan(0.03), masked(0.05);
    RandomData d;
    for (std::size_t i = 0; i < n; ++i) {
        const bool c = changed(rng);
        // Changed points score a little higher on average: an informative but imperfect ranking.
        float s = static_cast<float>(grid(rng) + (c ? 10 : 0)) * 0.25f;
        if (nan(rng)) s = std::numeric_limits<float>::quiet_NaN();
        d.scores.push_back(s);
        d.truth.push_back(c ? 1 : 0);
        d.valid.push_back(masked(rng) ? 0 : 1);
    }
    return d;
}

TEST(Sweep, MatchesBruteForceAtEveryThresholdWithTies) {
    for (unsigned seed : {1u, 2u, 3u}) {
        const RandomData d = random_data(2000, seed);
        auto curve = sweep(d.scores, d.truth, d.valid, 0);
        ASSERT_TRUE(curve.ok());
        // Distinct counted scores, descending: one curve point each.
        std::vector<float> distinct;
        for (std::size_t i = 0; i < d.scores.size(); ++i)
            if (!std::isnan(d.scores[i]) && d.valid[i]) distinct.push_back(d.scores[i]);
        std::sort(distinct.begin(), distinct.end(), std::greater<>());
        distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
        ASSERT_EQ(curve->size(), distinct.size());
        for (std::size_t k = 0; k < distinct.size(); ++k) {
            const CurvePoint want = brute_point(d.scores, d.truth, d.valid, distinct[k]);
            const CurvePoint& got = (*curve)[k];
            EXPECT_EQ(got.threshold, want.threshold);
            EXPECT_NEAR(got.precision, want.precision, 1e-12);
            EXPECT_NEAR(got.recall, want.recall, 1e-12);
            EXPECT_NEAR(got.fpr, want.fpr, 1e-12);
            EXPECT_NEAR(got.tpr, want.tpr, 1e-12);
        }
        EXPECT_DOUBLE_EQ(curve->back().tpr, 1.0);
        EXPECT_DOUBLE_EQ(curve->back().fpr, 1.0);
    }
}

TEST(Sweep, AucEqualsPairwiseProbabilityWithHalfTies) {
    // Oracle O(n^2): P(changed score > unchanged score) + 0.5 P(equal).
    const RandomData d = random_data(1500, 7);
    double wins = 0, pairs = 0;
    for (std::size_t i = 0; i < d.scores.size(); ++i) {
        if (std::isnan(d.scores[i]) || !d.valid[i] || !d.truth[i]) continue;
        for (std::size_t j = 0; j < d.scores.size(); ++j) {
            if (std::isnan(d.scores[j]) || !d.valid[j] || d.truth[j]) continue;
            pairs += 1;
            wins += d.scores[i] > d.scores[j] ? 1.0 : (d.scores[i] == d.scores[j] ? 0.5 : 0.0);
        }
    }
    auto auc = roc_auc(d.scores, d.truth, d.valid);
    ASSERT_TRUE(auc.ok());
    EXPECT_NEAR(*auc, wins / pairs, 1e-12);
    EXPECT_GT(*auc, 0.6);  // the ranking is informative
}

TEST(Sweep, AverageMatchesBruteForceStepSum) {
    // AP = sum over distinct thresholds of (R_k - R_{k-1}) P_k, each term from the oracle.
    const RandomData d = random_data(1000, 11);
    std::vector<float> distinct;
    for (std::size_t i = 0; i < d.scores.size(); ++i)
        if (!std::isnan(d.scores[i]) && d.valid[i]) distinct.push_back(d.scores[i]);
    std::sort(distinct.begin(), distinct.end(), std::greater<>());
    distinct.erase(std::unique(distinct.begin(), distinct.end()), distinct.end());
    double want = 0, prev_r = 0;
    for (float thr : distinct) {
        const CurvePoint p = brute_point(d.scores, d.truth, d.valid, thr);
        want += (p.recall - prev_r) * p.precision;
        prev_r = p.recall;
    }
    auto ap = average_precision(d.scores, d.truth, d.valid);
    ASSERT_TRUE(ap.ok());
    EXPECT_NEAR(*ap, want, 1e-12);
}

TEST(Sweep, AucOfPerfectReversedAndConstantRankings) {
    const Labels truth = {1, 1, 1, 0, 0, 0, 0};
    const std::vector<float> perfect = {0.9f, 0.8f, 0.7f, 0.3f, 0.2f, 0.1f, 0.0f};
    const std::vector<float> reversed = {0.0f, 0.1f, 0.2f, 0.7f, 0.8f, 0.9f, 1.0f};
    const std::vector<float> constant(7, 0.5f);
    EXPECT_DOUBLE_EQ(*roc_auc(perfect, truth), 1.0);
    EXPECT_DOUBLE_EQ(*roc_auc(reversed, truth), 0.0);
    EXPECT_DOUBLE_EQ(*roc_auc(constant, truth), 0.5);  // one point (1,1): triangle 0.5
    EXPECT_DOUBLE_EQ(*average_precision(perfect, truth), 1.0);
    // Constant scores: one step to recall 1 at precision 3/7.
    EXPECT_DOUBLE_EQ(*average_precision(constant, truth), 3.0 / 7.0);
}

TEST(Sweep, TiesSwitchTogether) {
    // scores 2,1,1,1,0 with truth 1,1,0,0,1: thresholds 2,1,0.
    // t=2: tp1 fp0; t=1: tp2 fp2 (the three 1s switch at once); t=0: tp3 fp2.
    const std::vector<float> s = {2, 1, 1, 1, 0};
    const Labels t = {1, 1, 0, 0, 1};
    auto c = sweep(s, t);
    ASSERT_TRUE(c.ok());
    ASSERT_EQ(c->size(), 3u);
    EXPECT_FLOAT_EQ((*c)[1].threshold, 1.0f);
    EXPECT_DOUBLE_EQ((*c)[1].precision, 0.5);     // 2/4
    EXPECT_DOUBLE_EQ((*c)[1].recall, 2.0 / 3.0);  // 2/3
    EXPECT_DOUBLE_EQ((*c)[1].fpr, 1.0);           // 2/2
    // AUC trapezoids: (0,0)->(0,1/3): 0; ->(1,2/3): 0.5; ->(1,1): 0. Total 0.5.
    EXPECT_DOUBLE_EQ(roc_auc(*c), 0.5);
    // AP: (1/3)*1 + (1/3)*0.5 + (1/3)*0.6 = 0.7.
    EXPECT_NEAR(average_precision(*c), 0.7, 1e-15);
}

TEST(Sweep, DecimatesEvenlyKeepingEnds) {
    const RandomData d = random_data(3000, 5);
    auto full = sweep(d.scores, d.truth, d.valid, 0);
    auto dec = sweep(d.scores, d.truth, d.valid, 10);
    ASSERT_TRUE(full.ok() && dec.ok());
    ASSERT_GT(full->size(), 10u);
    ASSERT_EQ(dec->size(), 10u);
    EXPECT_EQ(dec->front().threshold, full->front().threshold);
    EXPECT_EQ(dec->back().threshold, full->back().threshold);
    for (std::size_t k = 1; k < dec->size(); ++k)
        EXPECT_GT((*dec)[k - 1].threshold, (*dec)[k].threshold);
    auto one = sweep(d.scores, d.truth, d.valid, 1);
    ASSERT_EQ(one->size(), 1u);
    EXPECT_DOUBLE_EQ(one->front().tpr, 1.0);
    // Fewer distinct scores than the cap: unchanged.
    EXPECT_EQ(sweep(d.scores, d.truth, d.valid, 100000)->size(), full->size());
}

TEST(Sweep, DegenerateInputs) {
    const std::vector<float> s = {0.1f, 0.5f};
    EXPECT_FALSE(sweep(s, Labels{1}).ok());                // size mismatch
    EXPECT_FALSE(sweep(s, Labels{1, 0}, Labels{1}).ok());  // mask size mismatch
    auto none = sweep(std::vector<float>(2, std::numeric_limits<float>::quiet_NaN()), Labels{1, 0});
    ASSERT_TRUE(none.ok());
    EXPECT_TRUE(none->empty());
    EXPECT_TRUE(std::isnan(roc_auc(*none)));
    EXPECT_TRUE(std::isnan(average_precision(*none)));
    // No changed points in the truth: recall and tpr undefined, so are AUC and AP.
    auto neg = sweep(s, Labels{0, 0});
    ASSERT_TRUE(neg.ok());
    EXPECT_TRUE(std::isnan(neg->back().tpr));
    EXPECT_DOUBLE_EQ(neg->back().fpr, 1.0);
    EXPECT_TRUE(std::isnan(roc_auc(*neg)));
    EXPECT_TRUE(std::isnan(average_precision(*neg)));
    // No unchanged points: fpr undefined, AUC undefined; AP is 1.
    auto pos = sweep(s, Labels{1, 1});
    EXPECT_TRUE(std::isnan(roc_auc(*pos)));
    EXPECT_DOUBLE_EQ(average_precision(*pos), 1.0);
}

}  // namespace
}  // namespace mapdiff
