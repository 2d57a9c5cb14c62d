// gmm-sdp against closed forms and known answers: EM recovers mixtures drawn from known Gaussians
// (and matches each cluster's own sample moments when the clusters are far apart), eq. 6 picks
// the true number of components, a split follows the stated formulas exactly, the E-step stays
// finite far from every component, the build is deterministic, the model file round-trips, and
// on the simulated office the novelties are found.

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <tuple>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/core/veil.hpp"
#include "mapdiff/eval/metrics.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/methods/gmm_cost.hpp"
#include "mapdiff/methods/gmm_detect.hpp"
#include "mapdiff/methods/gmm_em.hpp"
#include "mapdiff/methods/gmm_model_file.hpp"
#include "mapdiff/methods/gmm_sdp.hpp"
#include "mapdiff/methods/gmm_split.hpp"
#include "mapdiff/methods/gmm_split_em.hpp"
#include "mapdiff/methods/gmm_tiles.hpp"
#include "mapdiff/methods/ndt_sdp.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/random.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;
using namespace mapdiff::gmm;

namespace {

struct Drawn {
    std::vector<Eigen::Vector3d> points;
    std::vector<int> label;
};

// n points from the mixture, each component's share exactly round(weight n), in a fixed order.
Drawn draw(const Mixture& truth, std::size_t n, std::uint64_t seed) {
    sim::Rng rng(seed);
    Drawn d;
    for (std::size_t i = 0; i < truth.size(); ++i) {
        const Eigen::Matrix3d l = truth[i].covariance.llt().matrixL();
        const auto count = static_cast<std::size_t>(std::lround(truth[i].weight * n));
        for (std::size_t j = 0; j < count; ++j) {
            const Eigen::Vector3d z(rng.normal(), rng.normal(), rng.normal());
            d.points.push_back(truth[i].mean + l * z);
            d.label.push_back(static_cast<int>(i));
        }
    }
    return d;
}

std::vector<Eigen::Vector3f> as_float(const std::vector<Eigen::Vector3d>& p) {
    std::vector<Eigen::Vector3f> out(p.size());
    for (std::size_t i = 0; i < p.size(); ++i) out[i] = p[i].cast<float>();
    return out;
}

Eigen::Matrix3d rotated(const Eigen::Vector3d& variances,
                        double angle,
                        const Eigen::Vector3d& axis) {
    const Eigen::Matrix3d r = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
    return r * variances.asDiagonal() * r.transpose();
}

// Three well separated, differently shaped components.
Mixture three() {
    return {{0.5, {0, 0, 0}, rotated({1.0, 0.2, 0.05}, 0.4, {0, 0, 1})},
            {0.3, {10, 0, 2}, rotated({0.5, 0.5, 0.1}, 1.0, {1, 1, 0})},
            {0.2, {3, 9, -4}, rotated({0.3, 0.1, 0.1}, 0.7, {0, 1, 1})}};
}

struct SampleMoments {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();  // divided by n (ML)
    std::size_t n = 0;
};
SampleMoments moments_of(const Drawn& d, int label) {
    SampleMoments m;
    for (std::size_t t = 0; t < d.points.size(); ++t)
        if (d.label[t] == label) {
            m.mean += d.points[t];
            ++m.n;
        }
    m.mean /= static_cast<double>(m.n);
    for (std::size_t t = 0; t < d.points.size(); ++t)
        if (d.label[t] == label) {
            const Eigen::Vector3d e = d.points[t] - m.mean;
            m.covariance += e * e.transpose();
        }
    m.covariance /= static_cast<double>(m.n);
    return m;
}

}  // namespace

TEST(GmmEm, RecoversAMixtureDrawnFromKnownGaussians) {
    const Mixture truth = three();
    const Drawn d = draw(truth, 6000, 11);
    // Start away from the answer: shifted means, unit covariances, equal weights.
    Mixture init;
    for (const Component& c : truth)
        init.push_back(
            {1.0 / 3, c.mean + Eigen::Vector3d(0.7, -0.5, 0.4), Eigen::Matrix3d::Identity()});
    EmSettings s;
    s.tolerance = 1e-10;
    s.max_iterations = 500;
    const EmOutcome em = run_em(d.points, init, s, {}, 2);
    ASSERT_TRUE(em.ok);
    ASSERT_EQ(em.mixture.size(), 3u);
    for (std::size_t i = 0; i < 3; ++i) {
        const Component& c = em.mixture[i];
        // The clusters are tens of standard deviations apart, so the posteriors are 0 or 1 to
        // double precision and EM's fixed point is each cluster's own ML estimate.
        const SampleMoments m = moments_of(d, static_cast<int>(i));
        EXPECT_NEAR(c.weight, static_cast<double>(m.n) / d.points.size(), 1e-9);
        EXPECT_LT((c.mean - m.mean).norm(), 1e-8);
        EXPECT_LT((c.covariance - m.covariance).norm(), 1e-8);
        // And against the generating parameters: sampling error of the mean is
        // sqrt(lambda_max / n); 5 of those.
        const double lmax = truth[i].covariance.eigenvalues().real().maxCoeff();
        EXPECT_LT((c.mean - truth[i].mean).norm(), 5 * std::sqrt(lmax / m.n));
        EXPECT_LT((c.covariance - truth[i].covariance).norm(), 5 * lmax * std::sqrt(2.0 / m.n) * 3);
    }
}

TEST(GmmEm, OverlappingComponentsAreRecoveredWithinSamplingError) {
    // Two components 3 sigma apart overlap: EM must undo the mixing itself.
    const Mixture truth{{0.6, {0, 0, 0}, Eigen::Matrix3d::Identity()},
                        {0.4, {3, 0, 0}, Eigen::Vector3d(0.5, 1, 1).asDiagonal()}};
    const Drawn d = draw(truth, 20000, 5);
    Mixture init{{0.5, {-1, 0.5, 0}, Eigen::Matrix3d::Identity()},
                 {0.5, {4, -0.5, 0}, Eigen::Matrix3d::Identity()}};
    EmSettings s;
    s.tolerance = 1e-9;
    s.max_iterations = 1000;
    const EmOutcome em = run_em(d.points, init, s, {}, 1);
    ASSERT_TRUE(em.ok);
    ASSERT_EQ(em.mixture.size(), 2u);
    for (std::size_t i = 0; i < 2; ++i) {
        EXPECT_NEAR(em.mixture[i].weight, truth[i].weight, 0.02);
        EXPECT_LT((em.mixture[i].mean - truth[i].mean).norm(), 0.05);
        EXPECT_LT((em.mixture[i].covariance - truth[i].covariance).norm(), 0.1);
    }
    // EM never lowers the likelihood: its result beats the starting point and the truth is no
    // better than the fitted maximum.
    EXPECT_GT(em.stats.log_likelihood, log_likelihood(d.points, init, 1));
    EXPECT_GE(em.stats.log_likelihood, log_likelihood(d.points, truth, 1));
}

namespace {

void expect_same_statistics(const Statistics& a, const Statistics& b) {
    EXPECT_EQ(a.log_likelihood, b.log_likelihood);  // bit for bit
    EXPECT_EQ(a.owner, b.owner);
    ASSERT_EQ(a.moments.size(), b.moments.size());
    for (std::size_t i = 0; i < a.moments.size(); ++i) {
        const Moments &x = a.moments[i], &y = b.moments[i];
        EXPECT_EQ(x.r, y.r) << i;
        EXPECT_EQ(x.s1, y.s1) << i;
        for (int j = 0; j < 6; ++j) EXPECT_EQ(x.s2[j], y.s2[j]) << i;
        EXPECT_EQ(x.hard, y.hard) << i;
        EXPECT_EQ(x.hard_term, y.hard_term) << i;
    }
}

}  // namespace

Mixture scattered(std::size_t k, std::uint64_t seed);  // below

// The E-step's array evaluation against the per-component formula (gmm_mixture.hpp).
TEST(GmmMixture, ArrayEvaluationEqualsEachComponentsDensityBitForBit) {
    const Mixture m = scattered(61, 5);
    std::vector<Prepared> prepared;
    ASSERT_TRUE(prepare(m, prepared));
    const PreparedArrays arrays = as_arrays(prepared);
    sim::Rng rng(6);
    std::vector<double> l(m.size());
    for (int t = 0; t < 3000; ++t) {
        const double s = t % 10 == 0 ? 100.0 : 1.0;  // some points far from everything
        const Eigen::Vector3d x(s * rng.uniform(-1, 7), s * rng.uniform(-1, 5),
                                s * rng.uniform(-1, 4));
        const std::size_t best = log_weighted_densities(arrays, x, l.data());
        std::size_t first_max = 0;
        for (std::size_t i = 0; i < m.size(); ++i) {
            ASSERT_EQ(l[i], log_weighted_density(prepared[i], x)) << t << " " << i;
            if (l[i] > l[first_max]) first_max = i;
        }
        EXPECT_EQ(best, first_max);
    }
}

// After a split, the E-step that replays the points the halves cannot reach equals the full
// E-step bit for bit, for every component split, on 1 and 3 threads; with one component per
// cluster (three clusters far apart) it replays the points of the other two. Its kept terms
// serve a second replay just as the full E-step's would.
TEST(GmmEm, ReplayAfterASplitEqualsTheFullEStepBitForBit) {
    const Drawn d = draw(three(), 20000, 11);
    std::vector<double> term(d.points.size());
    for (std::size_t t = 0; t < term.size(); ++t) term[t] = std::sin(0.37 * static_cast<double>(t));
    Replay keep;
    keep.keep_terms = true;
    EmOutcome em = run_em(d.points, {sample_component(as_float(d.points), 0)}, {}, term, 1, keep);
    ASSERT_TRUE(em.ok);
    em = run_em(d.points, split_component(em.mixture, 0), {}, term, 1, keep);
    ASSERT_TRUE(em.ok);
    ASSERT_EQ(em.mixture.size(), 2u);
    EmOutcome three_em = run_em(d.points, split_component(em.mixture, 0), {}, term, 1, keep);
    ASSERT_TRUE(three_em.ok);
    ASSERT_EQ(three_em.mixture.size(), 3u);
    for (const EmOutcome* from : {&em, &three_em}) {
        for (std::size_t i = 0; i < from->mixture.size(); ++i) {
            const Mixture next = split_component(from->mixture, i);
            Statistics full, replayed, replayed3;
            ASSERT_TRUE(expectation(d.points, next, term, 1, full, keep));
            Replay r = keep;
            r.previous = &from->stats;
            r.replaced = i;
            ASSERT_TRUE(expectation(d.points, next, term, 1, replayed, r));
            ASSERT_TRUE(expectation(d.points, next, term, 3, replayed3, r));
            EXPECT_EQ(full.replayed, 0u);
            // With one component per cluster, a split leaves two clusters' points untouched.
            if (from == &three_em) {
                EXPECT_GT(replayed.replayed, d.points.size() / 4) << i;
            }
            EXPECT_LT(replayed.replayed, d.points.size()) << i;
            EXPECT_EQ(replayed3.replayed, replayed.replayed);
            expect_same_statistics(full, replayed);
            expect_same_statistics(full, replayed3);
            // A second split, replayed from the replayed E-step's terms.
            const Mixture again = split_component(next, next.size() - 1);
            Statistics full2, replayed2;
            ASSERT_TRUE(expectation(d.points, again, term, 1, full2));
            Replay r2;
            r2.previous = &replayed;
            r2.replaced = next.size() - 1;
            ASSERT_TRUE(expectation(d.points, again, term, 1, replayed2, r2));
            if (from == &three_em) {
                EXPECT_GT(replayed2.replayed, 0u);
            }
            expect_same_statistics(full2, replayed2);
        }
    }
}

void expect_same_terms(const Statistics& a, const Statistics& b) {
    ASSERT_EQ(a.terms.chunks.size(), b.terms.chunks.size());
    for (std::size_t c = 0; c < a.terms.chunks.size(); ++c) {
        const PointTerms::Chunk &x = a.terms.chunks[c], &y = b.terms.chunks[c];
        EXPECT_EQ(x.begin, y.begin) << c;
        EXPECT_EQ(x.best, y.best) << c;
        EXPECT_EQ(x.log_likelihood, y.log_likelihood) << c;
        ASSERT_EQ(x.terms.size(), y.terms.size()) << c;
        for (std::size_t e = 0; e < x.terms.size(); ++e) {
            EXPECT_EQ(x.terms[e].component, y.terms[e].component) << c << " " << e;
            EXPECT_EQ(x.terms[e].posterior, y.terms[e].posterior) << c << " " << e;
        }
    }
}

// The E-step pruned by cells (gmm_em.cpp) against every component evaluated at every point:
// the same statistics and kept terms bit for bit, on 1 and 3 threads, with under two thirds of the
// densities evaluated; points far from every component included. The replayed E-step after a
// split reuses the cells and equals the full one too.
TEST(GmmEm, PruningByCellsEqualsTheFullEStepBitForBit) {
    const Mixture m = scattered(61, 21);
    Drawn d = draw(m, 30000, 22);
    sim::Rng rng(23);
    for (int t = 0; t < 300; ++t)
        d.points.emplace_back(rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-5, 10));
    std::vector<double> term(d.points.size());
    for (std::size_t t = 0; t < term.size(); ++t) term[t] = std::cos(0.21 * static_cast<double>(t));
    Replay all;
    all.keep_terms = true;
    all.prune_by_cells = false;
    Replay pruned;
    pruned.keep_terms = true;
    Statistics full, one, three;
    ASSERT_TRUE(expectation(d.points, m, term, 1, full, all));
    ASSERT_TRUE(expectation(d.points, m, term, 1, one, pruned));
    ASSERT_TRUE(expectation(d.points, m, term, 3, three, pruned));
    EXPECT_EQ(full.evaluated, d.points.size() * 64);  // 61 components, padded to 64
    EXPECT_LT(3 * one.evaluated, 2 * full.evaluated);
    EXPECT_EQ(three.evaluated, one.evaluated);
    expect_same_statistics(full, one);
    expect_same_statistics(full, three);
    expect_same_terms(full, one);
    expect_same_terms(full, three);

    const Mixture next = split_component(m, 7);
    Statistics full_split, replayed;
    ASSERT_TRUE(expectation(d.points, next, term, 1, full_split, all));
    Replay r = pruned;
    r.previous = &one;
    r.replaced = 7;
    ASSERT_TRUE(expectation(d.points, next, term, 1, replayed, r));
    EXPECT_GT(replayed.replayed, 0u);
    EXPECT_EQ(replayed.cells, one.cells);
    expect_same_statistics(full_split, replayed);
    expect_same_terms(full_split, replayed);

    // No points, and a non-finite one (no cells then): the same answers as without pruning.
    Statistics none;
    EXPECT_TRUE(expectation({}, m, {}, 1, none));
    const std::vector<Eigen::Vector3d> bad = {
        d.points[0], Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN())};
    Statistics a, b;
    Replay unpruned;
    unpruned.prune_by_cells = false;
    EXPECT_EQ(expectation(bad, m, {}, 1, a), expectation(bad, m, {}, 1, b, unpruned));
}

TEST(GmmEm, AComponentThatLosesItsPointsIsRemoved) {
    const Mixture truth{{1.0, {0, 0, 0}, Eigen::Matrix3d::Identity()}};
    const Drawn d = draw(truth, 2000, 3);
    Mixture init{{0.5, {0, 0, 0}, Eigen::Matrix3d::Identity()},
                 {0.5, {500, 0, 0}, Eigen::Matrix3d::Identity()}};  // nothing near it
    const EmOutcome em = run_em(d.points, init, {}, {}, 1);
    ASSERT_TRUE(em.ok);
    ASSERT_EQ(em.mixture.size(), 1u);
    EXPECT_DOUBLE_EQ(em.mixture[0].weight, 1.0);
}

TEST(GmmEm, EStepIsFiniteForPointsFarFromEveryComponent) {
    // Thin components: at 1e4 m every density underflows to exactly 0 in double.
    const Mixture m{{0.5, {0, 0, 0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()},
                    {0.5, {1, 0, 0}, Eigen::Vector3d(1e-4, 1e-4, 1e-4).asDiagonal()}};
    const std::vector<Eigen::Vector3d> far{{1e4, 0, 0}, {-1e4, 5e3, 0}, {0.5, 0, 0}};
    Statistics s;
    ASSERT_TRUE(expectation(far, m, {}, 1, s));
    EXPECT_TRUE(std::isfinite(s.log_likelihood));
    // Every point's posteriors still sum to one.
    EXPECT_NEAR(s.moments[0].r + s.moments[1].r, 3.0, 1e-12);
    // The nearer component takes the point at +1e4 (log-space keeps the comparison).
    const std::vector<Eigen::Vector3d> one{{1e4, 0, 0}};
    ASSERT_TRUE(expectation(one, m, {}, 1, s));
    EXPECT_NEAR(s.moments[1].r, 1.0, 1e-12);
    // Closed form for the log-likelihood of that point: log(0.5 phi_2(x)) dominates.
    const double d2 = (1e4 - 1) * (1e4 - 1) / 1e-4;
    const double expected =
        std::log(0.5) - 0.5 * (3 * std::log(2 * std::numbers::pi) + std::log(1e-12)) - 0.5 * d2;
    EXPECT_NEAR(s.log_likelihood, expected, 1e-9 * std::abs(expected));
    // Detection: p_diff 1 far away, 0 at a mean, finite everywhere.
    const std::vector<Eigen::Vector3f> q{{1e4f, 0, 0}, {0, 0, 0}};
    ScoreSettings paper;
    paper.chi_square = false;
    paper.threads = 1;
    const auto p = difference_probability(*make_score_index(m, 20.0), q, paper);
    EXPECT_EQ(p[0], 1.0f);
    EXPECT_NEAR(p[1], 0.0f, 1e-6);
}

// Many small components in random orientations (flat, linear and round), spread over a room:
// the case the spatial index of detection is for.
Mixture scattered(std::size_t k, std::uint64_t seed) {
    sim::Rng rng(seed);
    Mixture m;
    for (std::size_t i = 0; i < k; ++i) {
        const Eigen::Vector3d axis =
            Eigen::Vector3d(rng.normal(), rng.normal(), rng.normal()).normalized();
        const Eigen::Vector3d sd(rng.uniform(0.005, 0.3), rng.uniform(0.005, 0.3),
                                 rng.uniform(0.005, 0.05));
        m.push_back({rng.uniform(0.1, 1.0),
                     {rng.uniform(0, 6), rng.uniform(0, 4), rng.uniform(0, 3)},
                     rotated(sd, rng.uniform(0, 3.14), axis)});
    }
    double total = 0;
    for (const Component& c : m) total += c.weight;
    for (Component& c : m) c.weight /= total;
    return m;
}

// Detection against the rule written out in double with Eigen's inverse and determinant, over
// all components (no index): among the components with d2 <= reach, the most probable and every
// one with posterior > 0.1 explain x, d2 the nearest of them; none within reach gives 1.
TEST(GmmDetect, MatchesADirectEvaluationOfTheExplainingRule) {
    Mixture overlapping = three();
    // Two overlapping components, so that several posteriors exceed 0.1 somewhere.
    overlapping.push_back({0.2, {0.5, 0.2, 0}, rotated({0.8, 0.3, 0.2}, 1.2, {0, 0, 1})});
    for (Component& c : overlapping) c.weight /= 1.2;
    struct Case {
        Mixture m;
        Eigen::Vector3d lo, hi;  // where the queries are drawn
    };
    const std::vector<Case> cases{{overlapping, {-3, -3, -6}, {13, 12, 4}},
                                  {scattered(300, 5), {-0.5, -0.5, -0.5}, {6.5, 4.5, 3.5}}};
    sim::Rng rng(17);
    int shared = 0, unreached = 0;
    for (const Case& c : cases) {
        std::vector<Eigen::Vector3f> q;
        for (int i = 0; i < 4000; ++i)
            q.emplace_back(static_cast<float>(rng.uniform(c.lo.x(), c.hi.x())),
                           static_cast<float>(rng.uniform(c.lo.y(), c.hi.y())),
                           static_cast<float>(rng.uniform(c.lo.z(), c.hi.z())));
        q.push_back(Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN()));
        q.push_back({1e4f, -1e4f, 5e3f});  // far from everything
        for (double reach : {9.0, reach_for(threshold_d2(0.999, true))})
            for (bool chi : {false, true}) {
                ScoreSettings s;
                s.chi_square = chi;
                s.threads = 2;
                const std::vector<float> p =
                    difference_probability(*make_score_index(c.m, reach), q, s);
                ASSERT_EQ(p.size(), q.size());
                EXPECT_TRUE(std::isnan(p[q.size() - 2]));
                EXPECT_EQ(p.back(), 1.0f);
                for (std::size_t t = 0; t + 2 < q.size(); ++t) {
                    const Eigen::Vector3d x = q[t].cast<double>();
                    std::vector<double> l, d2;
                    for (const Component& g : c.m) {
                        const Eigen::Vector3d e = x - g.mean;
                        const double d = e.dot(g.covariance.inverse() * e);
                        if (d > reach) continue;
                        d2.push_back(d);
                        l.push_back(std::log(g.weight) -
                                    0.5 * std::log(std::pow(2 * std::numbers::pi, 3) *
                                                   g.covariance.determinant()) -
                                    0.5 * d);
                    }
                    if (l.empty()) {
                        ++unreached;
                        EXPECT_EQ(p[t], 1.0f) << t;
                        continue;
                    }
                    const double best = *std::max_element(l.begin(), l.end());
                    double total = 0;
                    for (double v : l) total += std::exp(v - best);
                    double nearest = std::numeric_limits<double>::infinity();
                    int explaining = 0;
                    for (std::size_t i = 0; i < l.size(); ++i)
                        if (l[i] == best || std::exp(l[i] - best) / total > 0.1) {
                            nearest = std::min(nearest, d2[i]);
                            ++explaining;
                        }
                    shared += explaining > 1;
                    const double expected =
                        chi ? ndt_sdp::chi_square3_cdf(nearest) : 1 - std::exp(-0.5 * nearest);
                    EXPECT_NEAR(p[t], expected, 1e-4) << t;
                }
            }
    }
    EXPECT_GT(shared, 100);     // the overlap case is exercised
    EXPECT_GT(unreached, 100);  // and the one nothing reaches
}

TEST(GmmDetect, ThresholdD2InvertsTheProbability) {
    for (double t : {0.5, 0.9, 0.99, 0.999, 0.9999}) {
        EXPECT_NEAR(ndt_sdp::chi_square3_cdf(threshold_d2(t, true)), t, 1e-12);
        EXPECT_NEAR(1 - std::exp(-0.5 * threshold_d2(t, false)), t, 1e-12);
    }
    EXPECT_NEAR(threshold_d2(0.9, false), 2 * std::log(10.0), 1e-12);  // the paper's 4.61
}

TEST(GmmCost, MatchesEquation6AndPicksTheTrueNumberOfComponents) {
    // Eq. 6 by hand for a 2-component mixture.
    const Mixture two{{0.25, {0, 0, 0}, Eigen::Matrix3d::Identity()},
                      {0.75, {1, 0, 0}, Eigen::Matrix3d::Identity()}};
    const double n = 1000, loglik = -1234.5;
    const double expected = loglik - 4.5 * (std::log(n * 0.25 / 12) + std::log(n * 0.75 / 12)) -
                            1.0 * std::log(n / 12) - 2 * 10 / 2.0;
    EXPECT_NEAR(mdl_cost(loglik, two, n), expected, 1e-9);

    // Four separated Gaussians: split-EM's cost peaks at k = 4.
    Mixture truth{{0.25, {0, 0, 0}, rotated({1.0, 0.3, 0.1}, 0.3, {0, 0, 1})},
                  {0.25, {12, 0, 0}, rotated({0.6, 0.6, 0.2}, 0.9, {1, 0, 1})},
                  {0.3, {0, 12, 3}, rotated({0.8, 0.2, 0.2}, 0.2, {0, 1, 0})},
                  {0.2, {10, 10, -6}, rotated({0.4, 0.4, 0.4}, 0.0, {0, 0, 1})}};
    const Drawn d = draw(truth, 8000, 21);
    for (const bool by_mass : {false, true}) {
        SplitEmSettings s;
        s.max_components = 12;
        s.split_attempts = 3;
        s.split_by_mass = by_mass;
        auto fit = split_em(as_float(d.points), s, {});
        ASSERT_TRUE(fit.ok()) << fit.error().message;
        EXPECT_EQ(fit->mixture.size(), 4u) << "split_by_mass " << by_mass;
        // The costs of the accepted steps rise, and the reported cost is eq. 6 of the result.
        for (std::size_t i = 1; i < fit->accepted_costs.size(); ++i)
            EXPECT_GT(fit->accepted_costs[i], fit->accepted_costs[i - 1]);
        EXPECT_NEAR(fit->cost,
                    mdl_cost(log_likelihood(d.points, fit->mixture, 1), fit->mixture, 8000),
                    1e-6 * std::abs(fit->cost));
        // Splitting a fifth time and refitting does not raise the cost (eq. 7's maximum).
        for (std::size_t i = 0; i < 4; ++i) {
            EmSettings em;
            const EmOutcome five = run_em(d.points, split_component(fit->mixture, i), em, {}, 1);
            ASSERT_TRUE(five.ok);
            if (five.mixture.size() == 5) {
                EXPECT_LT(mdl_cost(five.stats.log_likelihood, five.mixture, 8000), fit->cost);
            }
        }
    }
}

TEST(GmmSplit, FollowsTheStatedFormulasExactly) {
    const Eigen::Matrix3d r =
        Eigen::AngleAxisd(0.8, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    const Eigen::Matrix3d sigma = r * Eigen::Vector3d(0.25, 4.0, 1.0).asDiagonal() * r.transpose();
    const Mixture m{{0.4, {1, 2, 3}, Eigen::Matrix3d::Identity()}, {0.6, {-1, 0, 5}, sigma}};
    const Mixture s = split_component(m, 1);
    ASSERT_EQ(s.size(), 3u);
    EXPECT_EQ(s[0].mean, m[0].mean);  // the others untouched
    // lambda = 4 along r's second column: means mu +- sqrt(4) v, weights 0.3, covariances Sigma/4.
    const Eigen::Vector3d v = r.col(1);
    for (const Component* c : {&s[1], &s[2]}) {
        EXPECT_DOUBLE_EQ(c->weight, 0.3);
        EXPECT_LT((c->covariance - sigma / 4).norm(), 1e-15);
    }
    const Eigen::Vector3d a = s[1].mean - m[1].mean, b = s[2].mean - m[1].mean;
    EXPECT_LT((a + b).norm(), 1e-12);                          // symmetric about mu
    EXPECT_NEAR(a.norm(), 2.0, 1e-12);                         // sqrt(lambda)
    EXPECT_NEAR(std::abs(a.normalized().dot(v)), 1.0, 1e-12);  // along the main axis
}

TEST(GmmSplit, EntropiesAgreeWithClosedForms) {
    // Eq. 9: 1/2 log((2 pi e)^3 |Sigma|).
    const Eigen::Matrix3d sigma = Eigen::Vector3d(2, 0.5, 0.1).asDiagonal();
    EXPECT_NEAR(ideal_entropy(sigma),
                0.5 * std::log(std::pow(2 * std::numbers::pi * std::numbers::e, 3) * 0.1), 1e-12);
    EXPECT_NEAR(digamma(1), -0.5772156649015329, 1e-15);
    EXPECT_NEAR(digamma(10), 2.251752589066721, 1e-14);
    EXPECT_NEAR(digamma(1000), 6.907255195648812, 1e-13);
    // The real entropy of a Gaussian sample is close to its ideal entropy (gap near 0); a
    // bimodal sample fitted by one Gaussian has a large gap.
    const Mixture one{{1.0, {0, 0, 0}, sigma}};
    const Mixture twin{{0.5, {-3, 0, 0}, Eigen::Matrix3d::Identity() * 0.1},
                       {0.5, {3, 0, 0}, Eigen::Matrix3d::Identity() * 0.1}};
    const auto gap_of_one_gaussian_fit = [](const Drawn& d) {
        const auto f = as_float(d.points);
        const std::vector<double> terms = entropy_terms(f, 4, 1);
        const EmOutcome em = run_em(d.points, {sample_component(f, 0)}, {}, terms, 1);
        return entropy_gaps(em.mixture, em.stats, d.points.size(), 10)[0];
    };
    const double gaussian_gap = gap_of_one_gaussian_fit(draw(one, 8000, 2));
    const double bimodal_gap = gap_of_one_gaussian_fit(draw(twin, 8000, 2));
    EXPECT_LT(std::abs(gaussian_gap), 0.1);
    EXPECT_GT(bimodal_gap, 1.0);
}

// The two rankings on a case whose answers are known in closed form: a uniform cube of 20,000
// points (its Gaussian fit's gap is 3/2 log(2 pi e / 12) = 0.529 nats: a Gaussian's entropy with
// the cube's variance a^2/3 per axis less the cube's, 3 log 2a) beside 300 points in two tight
// clusters 6 m apart fitted as one (gap 1/2 log(9.01 / 0.01) - log 2 = 2.71). The per-point gap
// splits the small pair first; points times gap the cube (20,000 x 0.53 against 300 x 2.7).
TEST(GmmSplit, RanksByGapOrByPointsTimesGap) {
    sim::Rng rng(5);
    std::vector<Eigen::Vector3d> x;
    for (int t = 0; t < 20000; ++t)
        x.emplace_back(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-1, 1));
    for (int t = 0; t < 300; ++t)
        x.emplace_back(20 + (t % 2 ? 3 : -3) + 0.1 * rng.normal(), 0.1 * rng.normal(),
                       0.1 * rng.normal());
    const auto f = as_float(x);
    const std::vector<double> terms = entropy_terms(f, 4, 1);
    const Mixture start{{0.98, {0, 0, 0}, Eigen::Matrix3d::Identity() / 3},
                        {0.02, {20, 0, 0}, Eigen::Vector3d(9, 0.01, 0.01).asDiagonal()}};
    const EmOutcome em = run_em(x, start, {}, terms, 1);
    ASSERT_TRUE(em.ok);
    ASSERT_EQ(em.mixture.size(), 2u);
    ASSERT_EQ(em.stats.moments[0].hard, 20000u);
    ASSERT_EQ(em.stats.moments[1].hard, 300u);
    const std::vector<double> gap = split_scores(em.mixture, em.stats, x.size(), 10, false);
    const std::vector<double> mass = split_scores(em.mixture, em.stats, x.size(), 10, true);
    const std::vector<double> gaps = entropy_gaps(em.mixture, em.stats, x.size(), 10);
    EXPECT_EQ(gap, gaps);
    // The nearest-neighbour estimate overstates the entropy of points near the cube's faces,
    // so the gap comes out low: measured 0.467.
    EXPECT_NEAR(gap[0], 1.5 * std::log(2 * std::numbers::pi * std::numbers::e / 12), 0.1);
    EXPECT_NEAR(gap[1], 0.5 * std::log(9.01 / 0.01) - std::log(2.0), 0.15);
    EXPECT_GT(gap[1], gap[0]);
    EXPECT_DOUBLE_EQ(mass[0], 20000 * gaps[0]);
    EXPECT_DOUBLE_EQ(mass[1], 300 * gaps[1]);
    EXPECT_GT(mass[0], mass[1]);
    // A component too small to split scores -inf either way.
    const std::vector<double> small = split_scores(em.mixture, em.stats, x.size(), 301, true);
    EXPECT_TRUE(std::isinf(small[1]) && small[1] < 0);
}

TEST(GmmSplitEm, IsDeterministicAndIndependentOfTheThreadCount) {
    const Drawn d = draw(three(), 30000, 8);
    const auto f = as_float(d.points);
    RunContext one, two, four;
    one.threads = 1;
    two.threads = 2;
    four.threads = 4;
    for (const bool by_mass : {false, true}) {
        SplitEmSettings s;
        s.split_attempts = 2;
        s.split_by_mass = by_mass;
        auto a = split_em(f, s, one), b = split_em(f, s, two), c = split_em(f, s, four),
             again = split_em(f, s, two);
        ASSERT_TRUE(a.ok() && b.ok() && c.ok() && again.ok());
        for (const auto* r : {&b.value(), &c.value(), &again.value()}) {
            ASSERT_EQ(r->mixture.size(), a->mixture.size());
            EXPECT_EQ(r->cost, a->cost);  // bit for bit
            for (std::size_t i = 0; i < a->mixture.size(); ++i) {
                EXPECT_EQ(r->mixture[i].mean, a->mixture[i].mean);
                EXPECT_EQ(r->mixture[i].covariance, a->mixture[i].covariance);
                EXPECT_EQ(r->mixture[i].weight, a->mixture[i].weight);
            }
        }
    }
}

// Tiles against the plain split-EM run on each tile's points by hand: same components, weights
// scaled by the tile's share; tile 0 is one mixture; the thread count changes nothing.
TEST(GmmTiles, EachTileIsItsOwnSplitEmAndTheResultIsThreadIndependent) {
    // Two blobs 3 m apart in x, a third above the first (same column), a sparse 5-point tile.
    Mixture truth = three();
    Drawn d = draw(truth, 6000, 21);
    std::vector<Eigen::Vector3f> f = as_float(d.points);
    for (int i = 0; i < 5; ++i) f.push_back({20.5f + 0.01f * i, 0.5f, 0.2f * i});
    SplitEmSettings s;
    RunContext one, two;
    one.threads = 1;
    two.threads = 2;
    auto whole = split_em_tiled(f, s, 0.0, one);
    auto plain = split_em(f, s, one);
    ASSERT_TRUE(whole.ok() && plain.ok());
    EXPECT_EQ(whole->tiles, 1u);
    ASSERT_EQ(whole->fit.mixture.size(), plain->mixture.size());
    EXPECT_EQ(whole->fit.cost, plain->cost);

    const double tile = 4.0;
    auto a = split_em_tiled(f, s, tile, one), b = split_em_tiled(f, s, tile, two);
    ASSERT_TRUE(a.ok() && b.ok());
    ASSERT_EQ(a->fit.mixture.size(), b->fit.mixture.size());
    for (std::size_t i = 0; i < a->fit.mixture.size(); ++i) {
        EXPECT_EQ(a->fit.mixture[i].mean, b->fit.mixture[i].mean);
        EXPECT_EQ(a->fit.mixture[i].weight, b->fit.mixture[i].weight);
    }
    // By hand: columns of 4 m in x and y, in key order (x, then y).
    std::map<std::pair<int, int>, std::vector<Eigen::Vector3f>> columns;
    for (const auto& p : f)
        columns[{static_cast<int>(std::floor(p.x() / tile)),
                 static_cast<int>(std::floor(p.y() / tile))}]
            .push_back(p);
    EXPECT_EQ(a->tiles, columns.size());
    Mixture expected;
    for (const auto& [key, points] : columns) {
        Mixture part;
        if (points.size() >= 24) {
            auto r = split_em(points, s, one);
            ASSERT_TRUE(r.ok());
            part = r->mixture;
        } else {
            part = {sample_component(points, s.em.min_variance_m2)};
        }
        for (Component c : part) {
            c.weight *= static_cast<double>(points.size()) / static_cast<double>(f.size());
            expected.push_back(c);
        }
    }
    ASSERT_EQ(a->fit.mixture.size(), expected.size());
    double total = 0;
    for (std::size_t i = 0; i < expected.size(); ++i) {
        EXPECT_EQ(a->fit.mixture[i].mean, expected[i].mean);
        EXPECT_EQ(a->fit.mixture[i].covariance, expected[i].covariance);
        EXPECT_DOUBLE_EQ(a->fit.mixture[i].weight, expected[i].weight);
        total += a->fit.mixture[i].weight;
    }
    EXPECT_NEAR(total, 1.0, 1e-12);
}

TEST(GmmModelFile, RoundTripsExactlyAndRejectsBadFiles) {
    gmm_sdp::Model m;
    m.mixture = three();
    for (Component& c : m.mixture)
        c.covariance = (0.5 * (c.covariance + c.covariance.transpose())).eval();
    m.mixture[0].mean.x() = 0.1 + 1e-17;  // digits that need all 17 places
    m.origin = Eigen::Vector3d(512345.678, 4.25e6, -3.5);
    m.built_with.voxel_size_m = 0.03;
    m.built_with.tile_size_m = 1.5;
    m.tiles = 7;
    m.reference_size = 81234;
    m.em_points = 40000;
    m.cost = -12345.678901234567;
    m.log_likelihood = -9876.54321;
    m.em_iterations = 321;
    const std::string text = serialize(m);
    auto back = deserialize(text, "m.gmm");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(serialize(*back), text);
    EXPECT_EQ(back->origin, m.origin);
    EXPECT_EQ(back->mixture[0].mean, m.mixture[0].mean);
    EXPECT_EQ(back->mixture[2].covariance, m.mixture[2].covariance);
    EXPECT_EQ(back->built_with.voxel_size_m, 0.03);
    EXPECT_EQ(back->built_with.tile_size_m, 1.5);
    EXPECT_EQ(back->tiles, 7u);
    EXPECT_TRUE(back->reference_points.empty());
    EXPECT_TRUE(back->built_with.split_by_mass);  // the default
    gmm_sdp::Config built;                        // m's build settings but the ranking
    built.voxel_size_m = 0.03;
    built.tile_size_m = 1.5;
    {
        gmm_sdp::Model paper = m;
        paper.built_with.split_by_mass = false;
        auto again = deserialize(serialize(paper), "m.gmm");
        ASSERT_TRUE(again.ok()) << again.error().message;
        EXPECT_FALSE(again->built_with.split_by_mass);
        EXPECT_EQ(gmm_sdp::build_settings_differ(*again, built), "split_by_mass=false (now true)");
        // Version 4 (no split_by_mass line) was built by the per-point gap, so the defaults
        // refuse it by name.
        std::string v4 = serialize(m);
        v4.replace(0, v4.find('\n'), "mapdiff-gmm-model 4");
        const std::size_t by_mass = v4.find("split_by_mass 1\n");
        ASSERT_NE(by_mass, std::string::npos);
        v4.erase(by_mass, std::string("split_by_mass 1\n").size());
        auto old = deserialize(v4, "m.gmm");
        ASSERT_TRUE(old.ok()) << old.error().message;
        EXPECT_FALSE(old->built_with.split_by_mass);
        EXPECT_EQ(gmm_sdp::build_settings_differ(*old, built), "split_by_mass=false (now true)");
        EXPECT_EQ(old->mixture[0].mean, m.mixture[0].mean);
    }

    const auto rejects = [](std::string t, const std::string& what) {
        auto r = deserialize(t, "m.gmm");
        ASSERT_FALSE(r.ok()) << what;
        EXPECT_EQ(r.error().message.rfind("m.gmm: ", 0), 0u) << r.error().message;
        EXPECT_EQ(r.error().message.find('\n'), std::string::npos);
    };
    rejects("", "empty");
    rejects(text.substr(0, text.size() / 2), "truncated");
    rejects(text.substr(0, text.size() - 4), "no end");
    rejects(text + "junk\n", "trailing text");
    std::string v1 = text;
    v1.replace(0, v1.find('\n'), "mapdiff-gmm-model 1");
    rejects(v1, "version");
    std::string nan = text;
    nan.replace(nan.find("cost ") + 5, 1, "nan");
    rejects(nan, "nan");
    std::string weight = text;
    weight.replace(weight.find("\n0.5 ") + 1, 3, "0.6");
    rejects(weight, "weights");
    std::string indefinite = text;
    const std::size_t c0 = indefinite.find("\n0.5 ");
    indefinite.replace(c0, indefinite.find('\n', c0 + 1) - c0, "\n0.5 0 0 0 1 2 0 1 0 1");
    rejects(indefinite, "not positive definite");

    // Through the registry: save, load with the same parameters, and with others (an error).
    const auto dir = std::filesystem::temp_directory_path() / "mapdiff_test_gmm";
    std::filesystem::create_directories(dir);
    const auto path = dir / "model.gmm";
    ASSERT_TRUE(gmm_sdp::Method::save_model(path, m).ok());
    gmm_sdp::Config same;
    same.voxel_size_m = 0.03;
    same.tile_size_m = 1.5;
    auto loaded = gmm_sdp::Method::load_model(path, same);
    ASSERT_TRUE(loaded.ok()) << loaded.error().message;
    EXPECT_TRUE(loaded->index);  // indexed for scoring on load
    auto other = gmm_sdp::Method::load_model(path, gmm_sdp::Config{});
    ASSERT_FALSE(other.ok());
    EXPECT_NE(other.error().message.find("voxel_size_m=0.03"), std::string::npos)
        << other.error().message;
    EXPECT_FALSE(std::filesystem::exists(dir / "model.gmm.tmp"));
    std::filesystem::remove_all(dir);
}

// The reference's filters shape the fit where its sensor was known, so a file records them and
// a load with other values is an error; without a sensor they did nothing and are not checked.
TEST(GmmModelFile, RecordsTheReferenceFiltersThatApplied) {
    gmm_sdp::Model m;
    m.mixture = three();
    for (Component& c : m.mixture)
        c.covariance = (0.5 * (c.covariance + c.covariance.transpose())).eval();
    m.reference_sensor = true;
    m.built_with.veil_angle_deg = 15;
    m.built_with.min_range_m = 0.5;
    const std::string text = serialize(m);
    auto back = deserialize(text, "m.gmm");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_TRUE(back->reference_sensor);
    EXPECT_EQ(back->built_with.veil_angle_deg, 15);
    EXPECT_EQ(back->built_with.min_range_m, 0.5);
    EXPECT_TRUE(back->built_with.veil_filter);

    gmm_sdp::Config same;
    same.veil_angle_deg = 15;
    same.min_range_m = 0.5;
    EXPECT_EQ(gmm_sdp::build_settings_differ(*back, same), "");
    EXPECT_EQ(gmm_sdp::build_settings_differ(*back, gmm_sdp::Config{}),
              "veil_angle_deg=15 (now 20), min_range_m=0.5 (now 0)");
    gmm_sdp::Config off = same;
    off.veil_filter = false;
    off.veil_angle_deg = 30;  // the angle of a filter that is off is not compared
    EXPECT_EQ(gmm_sdp::build_settings_differ(*back, off), "veil_filter=true (now false)");
    gmm_sdp::Config grow = same;
    grow.veil_grow = true;  // grown mixed pixels left out of the fit: another mixture
    EXPECT_EQ(gmm_sdp::build_settings_differ(*back, grow), "veil_grow=false (now true)");
    back->reference_sensor = false;
    EXPECT_EQ(gmm_sdp::build_settings_differ(*back, off), "");

    // A version 2 file has no filter lines and reads as built without a known sensor.
    std::string v2 = text;
    v2.replace(0, v2.find('\n'), "mapdiff-gmm-model 2");
    for (const char* key : {"split_by_mass", "reference_sensor", "veil_filter", "veil_grow",
                            "veil_angle_deg", "min_range_m", "view"}) {
        const std::size_t at = v2.find(std::string("\n") + key + " ");
        ASSERT_NE(at, std::string::npos) << key;
        v2.erase(at + 1, v2.find('\n', at + 1) - at);
    }
    auto old = deserialize(v2, "m.gmm");
    ASSERT_TRUE(old.ok()) << old.error().message;
    EXPECT_FALSE(old->reference_sensor);
    EXPECT_EQ(old->mixture.size(), m.mixture.size());
    std::string angle = text;
    angle.replace(angle.find("veil_angle_deg 15"), 17, "veil_angle_deg 95");
    auto bad = deserialize(angle, "m.gmm");
    ASSERT_FALSE(bad.ok());
    EXPECT_NE(bad.error().message.find("veil_angle_deg must be in (0, 90)"), std::string::npos)
        << bad.error().message;
}

// The reference's rays go into the file (version 4), so a loaded model tests field_of_view as
// the built one does; a version 3 file has none and loads without them.
TEST(GmmModelFile, KeepsTheReferencesRays) {
    gmm_sdp::Model m;
    m.mixture = three();
    for (Component& c : m.mixture)
        c.covariance = (0.5 * (c.covariance + c.covariance.transpose())).eval();
    m.reference_sensor = true;
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(-5, 5);
    std::vector<Eigen::Vector3f> seen(3000);
    for (auto& p : seen) p = {std::abs(u(rng)) + 0.5f, u(rng), 0.3f * u(rng)};  // x > 0 only
    const Eigen::Vector3f sensor(0.25f, -0.5f, 1.0f);
    m.reference_view = std::make_shared<const SampledDirections>(seen, sensor, 1.0);
    const std::string text = serialize(m);
    auto back = deserialize(text, "m.gmm");
    ASSERT_TRUE(back.ok()) << back.error().message;
    ASSERT_TRUE(back->reference_view);
    EXPECT_EQ(serialize(*back), text);
    EXPECT_EQ(back->reference_view->sensor(), sensor);
    EXPECT_EQ(back->reference_view->size(), seen.size());
    std::size_t sampled = 0;
    for (int i = 0; i < 20000; ++i) {
        const Eigen::Vector3f q(u(rng), u(rng), u(rng));
        const bool a = m.reference_view->sampled(q);
        ASSERT_EQ(back->reference_view->sampled(q), a) << i;
        sampled += a;
    }
    EXPECT_GT(sampled, 1000u);  // both answers occur
    EXPECT_LT(sampled, 19000u);

    std::string v3 = text;
    v3.replace(0, v3.find('\n'), "mapdiff-gmm-model 3");
    v3.erase(v3.find("\nview ") + 1, v3.find("end\n") - v3.find("\nview ") - 1);
    v3.erase(v3.find("\nsplit_by_mass ") + 1, std::string("split_by_mass 0\n").size());
    auto old = deserialize(v3, "m.gmm");
    ASSERT_TRUE(old.ok()) << old.error().message;
    EXPECT_FALSE(old->reference_view);
    std::string broken = text;
    broken.replace(broken.find("\nview ") + 1, 6, "view 9");  // more rays than lines
    EXPECT_FALSE(deserialize(broken, "m.gmm").ok());
    std::string huge = text;  // a count no file holds: an error, not a 24 GB allocation
    huge.replace(huge.find("\nview ") + 1, 9, "view 1999999999");
    auto too_many = deserialize(huge, "m.gmm");
    ASSERT_FALSE(too_many.ok());
    EXPECT_EQ(too_many.error().message.rfind("m.gmm: ", 0), 0u) << too_many.error().message;
}

TEST(GmmSdp, IsRegisteredWithItsDefaults) {
    const MethodEntry* e = find_method("gmm-sdp");
    ASSERT_NE(e, nullptr);
    bool voxel = false;
    for (const ParamInfo& p : e->defaults) voxel |= p.key == "voxel_size_m" && p.value == "0.02";
    EXPECT_TRUE(voxel);
    EXPECT_FALSE(make_detector("gmm-sdp", {{"threshold", "1.5"}}).ok());
    EXPECT_FALSE(make_detector("gmm-sdp", {{"no_such_key", "1"}}).ok());
}

namespace {

double kappa_of(std::span<const std::uint8_t> predicted,
                std::span<const std::uint8_t> truth,
                std::span<const std::uint8_t> valid) {
    auto c = confusion(predicted, truth, valid);
    EXPECT_TRUE(c.ok());
    return c ? metrics(*c).kappa : 0.0;
}

std::vector<std::uint8_t> finite_mask(const PointCloud& cloud) {
    std::vector<std::uint8_t> v(cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) v[i] = cloud.points[i].allFinite();
    return v;
}

}  // namespace

// The simulated office of the paper (person, box, cylinder, one per scan). Scans are put in the
// world frame with their true poses: this measures the method, not the localisation. The bars
// are the goal, kappa 0.8, for the person (the paper's weakest case, 0.34) on both
// seeds, and 0.6 for the cylinder. The clouds carry no sensor pose here, so the veil filter has no
// rays and stays off: the box, on the floor beside the meeting table, is then missed by the
// per-point gap (kappa about 0 on every seed: light, wide components over the floor, the furniture
// and the table edge's mixed pixels explain it; by mass, the default, 0.495 on seed 1) and only
// checked not to be flagged wholesale wrong; the next test gives the sensors.
TEST(GmmSdp, FindsTheOfficeNoveltiesInBothDirections) {
    for (std::uint64_t seed : {1u, 2u}) {
        auto sim = sim::simulate_scenario("office", seed, {}, {});
        ASSERT_TRUE(sim.ok()) << sim.error().message;
        gmm_sdp::Config config;
        config.removed = false;
        auto model = gmm_sdp::build(sim->reference, config, {});
        ASSERT_TRUE(model.ok()) << model.error().message;
        // Tens of components, as the paper's 6 to 9 are far too few for d2 to separate a person.
        EXPECT_GT(model->mixture.size(), 20u);
        std::vector<double> kappa;
        for (std::size_t k = 0; k < sim->scans.size(); ++k) {
            const PointCloud scan = transform_to_origin(
                sim->scans[k].cloud, sim->scans[k].true_pose, sim->reference.origin);
            auto r = gmm_sdp::detect(*model, scan, config, {});
            ASSERT_TRUE(r.ok());
            kappa.push_back(kappa_of(r->scan_change, sim::change_labels(scan), finite_mask(scan)));
        }
        EXPECT_GT(kappa[0], 0.8) << "person, seed " << seed;
        EXPECT_GT(kappa[2], 0.6) << "cylinder, seed " << seed;
        EXPECT_GT(kappa[1], -0.05) << "box, seed " << seed;
        if (seed != 1) continue;
        // Removed direction, by swapping roles: the person's scan as the reference, the
        // reference as the scan; the person is gone, and the reference side says so.
        const PointCloud person = transform_to_origin(sim->scans[0].cloud, sim->scans[0].true_pose,
                                                      sim->reference.origin);
        gmm_sdp::Config both;
        auto swapped = gmm_sdp::build(person, both, {});
        ASSERT_TRUE(swapped.ok());
        auto r = gmm_sdp::detect(*swapped, sim->reference, both, {});
        ASSERT_TRUE(r.ok());
        ASSERT_EQ(r->reference_change.size(), person.size());
        std::vector<std::uint8_t> valid = finite_mask(person);
        for (std::size_t i = 0; i < valid.size(); ++i) valid[i] &= r->reference_observed[i];
        EXPECT_GT(kappa_of(r->reference_change, sim::change_labels(person), valid), 0.8);
    }
}

// With each cloud's sensor known (the reference's station, each scan's pose), the reference's
// mixed pixels are left out of the fit and the scan's are not new unless the surface they belong
// to is (veil_surface): the box is found. Measured, seed 1, by the per-point gap (the defaults
// until session 10): box kappa 0.835 (0.82 without field_of_view, 0.74 when no mixed pixel is ever
// new, about 0 without the filter), person 0.93, cylinder 0.87; by mass (now) 0.95 / 0.89 / 0.89
// (scripts/office_kappa.sh; six seeds in docs/reproduction.md). The
// model's flags are veiled_points' and veil_surfaces' on the reference.
TEST(GmmSdp, VeilFilterFindsTheOfficeBoxGivenTheSensors) {
    auto sim = sim::simulate_scenario("office", 1, {}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    PointCloud reference = sim->reference;
    reference.sensor_pose = sim->stations.front();
    gmm_sdp::Config config;
    config.removed = false;
    auto model = gmm_sdp::build(reference, config, {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    VeilConfig v;
    v.min_angle_deg = config.veil_angle_deg;
    const auto expected =
        veiled_points(reference.points, std::vector<std::uint8_t>(reference.size(), 1),
                      sensor_position(reference), v, 1);
    EXPECT_EQ(model->reference_veiled, expected);
    EXPECT_GT(std::count(expected.begin(), expected.end(), 1), 1000);
    EXPECT_EQ(model->reference_surface,
              veil_surfaces(reference.points, expected, sensor_position(reference), v, 1));
    std::vector<double> kappa;
    // field_of_view: the scan points it unflags lie where the reference's scanner has no ray;
    // by the simulator's labels none of them is new (measured 0 + 15 + 17 static points).
    std::size_t unseen = 0, unseen_new = 0;
    for (const sim::SimulatedScan& s : sim->scans) {
        PointCloud scan = transform_to_origin(s.cloud, s.true_pose, reference.origin);
        scan.sensor_pose = s.true_pose;
        auto r = gmm_sdp::detect(*model, scan, config, {});
        ASSERT_TRUE(r.ok());
        const std::vector<std::uint8_t> truth = sim::change_labels(scan);
        kappa.push_back(kappa_of(r->scan_change, truth, finite_mask(scan)));
        for (const Field& f : r->scan_fields) {
            if (f.name != "unseen") continue;
            const auto flags = f.as<std::uint8_t>();
            for (std::size_t i = 0; i < flags.size(); ++i) {
                unseen += flags[i];
                unseen_new += flags[i] && truth[i];
            }
        }
    }
    EXPECT_GT(unseen, 10u);
    EXPECT_EQ(unseen_new, 0u);
    EXPECT_GT(kappa[0], 0.8) << "person";
    EXPECT_GT(kappa[1], 0.8) << "box";  // 0.835 (0.794 with veil_grow)
    EXPECT_GT(kappa[2], 0.8) << "cylinder";
    // The box's own mixed pixels are what veil_surface gives back: without it they are never new.
    {
        gmm_sdp::Config never = config;
        never.veil_surface = false;
        const sim::SimulatedScan& s = sim->scans[1];
        PointCloud scan = transform_to_origin(s.cloud, s.true_pose, reference.origin);
        scan.sensor_pose = s.true_pose;
        auto r = gmm_sdp::detect(*model, scan, never, {});
        ASSERT_TRUE(r.ok());
        EXPECT_LT(kappa_of(r->scan_change, sim::change_labels(scan), finite_mask(scan)),
                  kappa[1] - 0.05);
    }
    // Removed side, roles swapped: the box's scan as the reference, the reference as the scan.
    // The box is gone, and its mixed pixels with it (measured 0.82; 0.74 without veil_surface).
    {
        const sim::SimulatedScan& s = sim->scans[1];
        PointCloud box = transform_to_origin(s.cloud, s.true_pose, reference.origin);
        box.sensor_pose = s.true_pose;
        gmm_sdp::Config both;
        auto swapped = gmm_sdp::build(box, both, {});
        ASSERT_TRUE(swapped.ok()) << swapped.error().message;
        std::vector<double> gone;
        for (bool surface : {true, false}) {
            both.veil_surface = surface;
            auto r = gmm_sdp::detect(*swapped, reference, both, {});
            ASSERT_TRUE(r.ok());
            std::vector<std::uint8_t> valid = finite_mask(box);
            for (std::size_t i = 0; i < valid.size(); ++i) valid[i] &= r->reference_observed[i];
            gone.push_back(kappa_of(r->reference_change, sim::change_labels(box), valid));
        }
        EXPECT_GT(gone[0], 0.8) << "box gone";
        EXPECT_LT(gone[1], gone[0] - 0.05) << "box gone without veil_surface";
    }
    // The same reference placed with reference_origin instead of its sensor pose.
    PointCloud placed = sim->reference;
    gmm_sdp::Config given = config;
    const Eigen::Vector3d station = sim->stations.front().translation();
    given.reference_origin = std::to_string(station.x()) + " " + std::to_string(station.y()) + " " +
                             std::to_string(station.z());
    auto same = gmm_sdp::build(placed, given, {});
    ASSERT_TRUE(same.ok()) << same.error().message;
    EXPECT_EQ(same->reference_veiled, expected);
}

namespace {

// Office seed 2, scan 1 (the box), with both sensors given: the reference and the scan in its
// frame.
struct SensedPair {
    PointCloud reference, scan;
};
Expected<SensedPair> office_seed2_box() {
    auto sim = sim::simulate_scenario("office", 2, {}, {});
    if (!sim) return sim.error();
    SensedPair p{sim->reference, {}};
    p.reference.sensor_pose = sim->stations.front();
    const sim::SimulatedScan& s = sim->scans[1];
    p.scan = transform_to_origin(s.cloud, s.true_pose, p.reference.origin);
    p.scan.sensor_pose = s.true_pose;
    return p;
}

}  // namespace

// Seed 2's box: without veil_grow a light component fitted to the 33 mixed pixels the filter
// missed at the edge of a dense veil (227 it caught) explains 72 box points. Measured: 0.82 with,
// 0.76 without. Not because the grown veil takes those 33 out (it takes 4 of them): the 259
// points it leaves out move split-EM's greedy path (44 components instead of 40), and the
// component, fitted again narrower, no longer reaches the box; 259 random points left out move
// this kappa as much (0.76 to 0.85 over five draws; docs/reproduction.md). A regression check of
// the option, not evidence for it.
TEST(GmmSdp, GrownVeilFindsTheBoxOfSeed2) {
    auto pair = office_seed2_box();
    ASSERT_TRUE(pair.ok()) << pair.error().message;
    const PointCloud& reference = pair->reference;
    const PointCloud& scan = pair->scan;
    std::vector<double> kappa;
    for (bool grow : {true, false}) {
        gmm_sdp::Config config;
        config.removed = false;
        config.split_by_mass = false;  // the path measured above; by mass see the next test
        config.veil_grow = grow;
        auto model = gmm_sdp::build(reference, config, {});
        ASSERT_TRUE(model.ok()) << model.error().message;
        auto r = gmm_sdp::detect(*model, scan, config, {});
        ASSERT_TRUE(r.ok());
        kappa.push_back(kappa_of(r->scan_change, sim::change_labels(scan), finite_mask(scan)));
    }
    EXPECT_GT(kappa[0], 0.8) << "with veil_grow";
    EXPECT_LT(kappa[1], kappa[0] - 0.03) << "without";
}

// Splits ranked by points times entropy gap (split_by_mass) against the per-point gap, seed 2's
// box with the sensors given: the per-point ranking splits a component of about 40 points, fitted
// to mixed pixels the filter missed, off from the rest, and it explains 72 box points (kappa
// 0.760, 40 components, the lightest 42 points); ranked by mass no component is that light
// (64 components, the lightest 70 points) and the box is found (0.889). Six seeds and random
// points left out in docs/reproduction.md.
TEST(GmmSdp, SplitByMassFindsTheBoxOfSeed2) {
    auto pair = office_seed2_box();
    ASSERT_TRUE(pair.ok()) << pair.error().message;
    const PointCloud& reference = pair->reference;
    const PointCloud& scan = pair->scan;
    std::vector<double> kappa, lightest;
    for (bool by_mass : {true, false}) {
        gmm_sdp::Config config;
        config.removed = false;
        config.split_by_mass = by_mass;
        auto model = gmm_sdp::build(reference, config, {});
        ASSERT_TRUE(model.ok()) << model.error().message;
        double w = 1;
        for (const Component& c : model->mixture) w = std::min(w, c.weight);
        lightest.push_back(w * static_cast<double>(model->em_points));
        auto r = gmm_sdp::detect(*model, scan, config, {});
        ASSERT_TRUE(r.ok());
        kappa.push_back(kappa_of(r->scan_change, sim::change_labels(scan), finite_mask(scan)));
    }
    EXPECT_GT(kappa[0], 0.85) << "ranked by mass";
    EXPECT_LT(kappa[1], 0.8) << "ranked by the per-point gap";
    EXPECT_GT(lightest[0], 60.0);
    EXPECT_LT(lightest[1], 50.0);
}

// The robot's own returns (the real room pair: 20 % of each scan within 0.5 m of its sensor).
// The office's scans are taken where its reference was, so each side gets a platform in turn:
// without min_range_m the reference's is gone and the scan's new (the other cloud has none);
// with it, neither, and the person is found as before. The platform here lies under the
// scanner, in directions the other cloud's UTM-30LX has no return in, so field_of_view already
// leaves most of it unjudged; it is off for the case without min_range_m.
TEST(GmmSdp, SelfReturnsWithinMinRangeAreNeverChanges) {
    auto sim = sim::simulate_scenario("office", 1, {}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> u(0, 1);
    auto with_platform = [&](PointCloud cloud) {
        const std::size_t first = cloud.size();
        const Eigen::Vector3f c = sensor_position(cloud);
        cloud.resize(first + 3000);
        for (std::size_t i = first; i < cloud.size(); ++i)
            cloud.points[i] = c + Eigen::Vector3f(0.4f * u(rng) - 0.2f, 0.4f * u(rng) - 0.2f,
                                                  -0.1f - 0.3f * u(rng));
        return cloud;
    };
    PointCloud reference = sim->reference;
    reference.sensor_pose = sim->stations.front();
    const sim::SimulatedScan& s = sim->scans[0];
    PointCloud scan = transform_to_origin(s.cloud, s.true_pose, reference.origin);
    scan.sensor_pose = s.true_pose;
    const PointCloud reference_robot = with_platform(reference);
    const PointCloud scan_robot = with_platform(scan);

    // Platform points flagged (new when the scan has it, gone when the reference has it), and
    // the person's kappa over the scan's other points.
    auto run = [&](const PointCloud& ref, const PointCloud& sc, double min_range_m,
                   bool field_of_view = true) {
        gmm_sdp::Config config;
        config.min_range_m = min_range_m;
        config.field_of_view = field_of_view;
        auto model = gmm_sdp::build(ref, config, {});
        EXPECT_TRUE(model.ok()) << model.error().message;
        auto r = gmm_sdp::detect(*model, sc, config, {});
        EXPECT_TRUE(r.ok()) << r.error().message;
        std::size_t flags = 0;
        for (std::size_t i = reference.size(); i < ref.size(); ++i) flags += r->reference_change[i];
        for (std::size_t i = scan.size(); i < sc.size(); ++i) flags += r->scan_change[i];
        std::vector<std::uint8_t> valid = finite_mask(sc);
        for (std::size_t i = scan.size(); i < sc.size(); ++i) valid[i] = 0;
        const double kappa = kappa_of(r->scan_change, sim::change_labels(sc), valid);
        std::printf(
            "min_range_m %.1f, field_of_view %d, platform in the %s: %zu flagged; person kappa "
            "%.3f\n",
            min_range_m, field_of_view, &ref == &reference ? "scan" : "reference", flags, kappa);
        return std::pair{flags, kappa};
    };
    // Measured: 1126 (reference) and 1135 (scan) of the 3000 platform points flagged without
    // min_range_m and field_of_view; 13 and 26 with field_of_view; the person kappa 0.926-0.934.
    EXPECT_GT(run(reference_robot, scan, 0.0, false).first, 1000u);
    EXPECT_GT(run(reference, scan_robot, 0.0, false).first, 1000u);
    EXPECT_LT(run(reference_robot, scan, 0.0).first, 100u);
    EXPECT_LT(run(reference, scan_robot, 0.0).first, 100u);
    for (const auto& [flags, kappa] :
         {run(reference_robot, scan, 0.5), run(reference, scan_robot, 0.5)}) {
        EXPECT_EQ(flags, 0u);
        EXPECT_GT(kappa, 0.8);
    }
}

// A beam that came back with nothing is written as 0 0 0 in its sensor's frame (the real
// Velodyne pair: 5,032 and 5,107 such points), i.e. at the sensor. They are not the scene: with
// 2,000 of them added to each cloud, every other point gets the flags it gets without them, on
// both sides (the oracle: the run without them), and they are neither new, gone nor observed.
// Fitted, they were a cluster at each sensor, 19 cm apart here: new on one side, gone on the other.
TEST(GmmSdp, PointsAtTheSensorAreNoReturns) {
    auto sim = sim::simulate_scenario("office", 1, {}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    PointCloud reference = sim->reference;
    reference.sensor_pose = sim->stations.front();
    const sim::SimulatedScan& s = sim->scans[0];
    PointCloud scan = transform_to_origin(s.cloud, s.true_pose, reference.origin);
    scan.sensor_pose = s.true_pose;
    const auto with_no_returns = [](PointCloud cloud) {
        const std::size_t first = cloud.size();
        const Eigen::Vector3f at = sensor_position(cloud);
        cloud.resize(first + 2000);
        for (std::size_t i = first; i < cloud.size(); ++i) cloud.points[i] = at;
        return cloud;
    };
    gmm_sdp::Config config;
    config.max_components = 8;  // short fits: the oracle holds for any mixture
    const auto run = [&](const PointCloud& ref, const PointCloud& sc) {
        auto model = gmm_sdp::build(ref, config, {});
        EXPECT_TRUE(model.ok()) << model.error().message;
        auto r = gmm_sdp::detect(*model, sc, config, {});
        EXPECT_TRUE(r.ok()) << r.error().message;
        return std::move(*r);
    };
    const ChangeResult plain = run(reference, scan);
    const ChangeResult padded = run(with_no_returns(reference), with_no_returns(scan));
    const auto head = [](const std::vector<std::uint8_t>& v, std::size_t n) {
        return std::vector<std::uint8_t>(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(n));
    };
    const auto tail = [](const std::vector<std::uint8_t>& v, std::size_t n) {
        return static_cast<std::size_t>(
            std::count(v.begin() + static_cast<std::ptrdiff_t>(n), v.end(), 1));
    };
    ASSERT_EQ(padded.scan_change.size(), scan.size() + 2000);
    ASSERT_EQ(padded.reference_change.size(), reference.size() + 2000);
    // Something to compare (measured: 63 scan points new with 8 components).
    EXPECT_GT(std::count(plain.scan_change.begin(), plain.scan_change.end(), 1), 20);
    EXPECT_GT(std::count(plain.reference_observed.begin(), plain.reference_observed.end(), 1),
              10000);
    EXPECT_EQ(head(padded.scan_change, scan.size()), plain.scan_change);
    EXPECT_EQ(head(padded.reference_change, reference.size()), plain.reference_change);
    EXPECT_EQ(head(padded.reference_observed, reference.size()), plain.reference_observed);
    EXPECT_EQ(tail(padded.scan_change, scan.size()), 0u);
    EXPECT_EQ(tail(padded.reference_change, reference.size()), 0u);
    EXPECT_EQ(tail(padded.reference_observed, reference.size()), 0u);
}

// The real room pair (PCL's room_scan1 and room_scan2, a "nothing changed" pair: every flag is
// false), placed with the pose of `mapdiff align --method ndt` from PCL's guess
// (docs/real-data.md). What split_by_mass flags when the scanners' platforms count is the
// scan's own scanner: most flags lie within 0.5 m of the scan's sensor (measured 21,512 of
// 24,598; 20,150 at 0.10 to 0.20 m, the base under the scanner). With both platforms left out
// (min_range_m, reference_origin) it flags fewer scan points than the per-point gap does
// (measured 2,596 against 3,652; docs/reproduction.md, "The room pair, traced").
TEST(GmmSdp, SplitByMassOnTheRealRoomFlagsTheScannersOwnHousing) {
    const std::filesystem::path room = std::filesystem::path(MAPDIFF_REAL_DATA) / "pcl-room";
    auto reference = io::read_cloud(room / "room_scan1.pcd");
    auto raw = io::read_cloud(room / "room_scan2.pcd");
    if (!reference || !raw) GTEST_SKIP() << "pcl-room not found under " << room.string();
    Eigen::Matrix4d m;
    m << 0.757444758, -0.652604990, 0.019600125, 1.967472074,  //
        0.652426732, 0.757697360, 0.015299359, 0.058917113,    //
        -0.024835401, 0.001199226, 0.999690835, 0.032697539,   //
        0, 0, 0, 1;
    Eigen::Isometry3d pose;
    pose.matrix() = m;
    PointCloud scan = transformed(*raw, pose);
    scan.sensor_pose = pose;
    const Eigen::Vector3f sensor = pose.translation().cast<float>();
    const auto run = [&](gmm_sdp::Config config) {
        config.removed = false;
        auto model = gmm_sdp::build(*reference, config, {});
        EXPECT_TRUE(model.ok()) << model.error().message;
        auto r = gmm_sdp::detect(*model, scan, config, {});
        EXPECT_TRUE(r.ok()) << r.error().message;
        std::size_t flagged = 0, near = 0;
        for (std::size_t i = 0; i < scan.size(); ++i) {
            if (!r->scan_change[i]) continue;
            ++flagged;
            near += (scan.points[i] - sensor).norm() < 0.5f;
        }
        return std::pair{flagged, near};
    };
    gmm_sdp::Config mass;
    ASSERT_TRUE(mass.split_by_mass);  // the default
    const auto [all, near] = run(mass);
    EXPECT_GT(all, scan.size() / 10);
    EXPECT_GT(near, all * 8 / 10);
    mass.reference_origin = "0 0 0";
    mass.min_range_m = 0.5;
    gmm_sdp::Config paper = mass;
    paper.split_by_mass = false;
    const auto [scene_mass, near_mass] = run(mass);
    const auto [scene_paper, near_paper] = run(paper);
    std::printf(
        "room: by mass %zu new (%zu within 0.5 m of the scan's sensor); platforms left out: "
        "by mass %zu, by the per-point gap %zu\n",
        all, near, scene_mass, scene_paper);
    EXPECT_EQ(near_mass, 0u);
    EXPECT_LT(scene_mass, scan.size() * 3 / 100);
    EXPECT_LT(scene_mass, scene_paper);
}
