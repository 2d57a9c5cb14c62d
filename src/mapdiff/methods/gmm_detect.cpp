#include "mapdiff/methods/gmm_detect.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/voxel.hpp"
#include "mapdiff/methods/ndt_sdp.hpp"

namespace mapdiff::gmm {

// The components one cell may hold within reach, copied into one array per coefficient (in
// float), so that scoring a point runs down contiguous memory and vectorises.
class ScoreIndex {
  public:
    struct Block {
        std::uint32_t begin = 0, count = 0;  // a cell's components in the arrays below
    };
    double reach_d2 = 0;
    bool valid = false;  // false: an empty mixture or a covariance not positive definite
    VoxelMap<Block> cells{1.0};
    std::vector<float> mx, my, mz, w00, w10, w11, w20, w21, w22, log_scale;

    void append(const Prepared& c) {
        const auto f = [](double v) { return static_cast<float>(v); };
        mx.push_back(f(c.mean.x()));
        my.push_back(f(c.mean.y()));
        mz.push_back(f(c.mean.z()));
        w00.push_back(f(c.w00));
        w10.push_back(f(c.w10));
        w11.push_back(f(c.w11));
        w20.push_back(f(c.w20));
        w21.push_back(f(c.w21));
        w22.push_back(f(c.w22));
        log_scale.push_back(f(c.log_scale));
    }
};

namespace {

using Block = ScoreIndex::Block;

// Where component i's ellipsoid d2 <= R lies: along each principal axis v_j (eigenvector of
// Sigma, eigenvalue lambda_j) its projection is mu.v_j +- sqrt(R lambda_j).
struct Reach {
    Eigen::Matrix3d axes;          // columns v_j
    Eigen::Vector3d centre, half;  // mu.v_j and sqrt(R lambda_j)
    Eigen::Vector3d box_half;      // half-sides of its axis-aligned box: sqrt(R Sigma_jj)
};

Reach reach_of(const Component& c, double reach_d2) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(c.covariance);
    Reach r;
    r.axes = eig.eigenvectors();
    r.centre = r.axes.transpose() * c.mean;
    r.half = (reach_d2 * eig.eigenvalues().cwiseMax(0)).cwiseSqrt();
    r.box_half = (reach_d2 * c.covariance.diagonal()).cwiseSqrt();
    return r;
}

// Separating axes: a cube (centre q, half-side h) misses the ellipsoid when, along some
// principal axis, their projections do not overlap (the cube's projection onto v has half
// width h |v|_1). Conservative: a cube that passes may still miss it.
bool may_meet(const Reach& r, const Eigen::Vector3d& q, double h) {
    for (int j = 0; j < 3; ++j) {
        const Eigen::Vector3d v = r.axes.col(j);
        if (std::abs(v.dot(q) - r.centre(j)) > r.half(j) + h * v.lpNorm<1>()) return false;
    }
    return true;
}

void index_components(const Mixture& mixture,
                      const std::vector<Prepared>& prepared,
                      double reach_d2,
                      ScoreIndex& out) {
    const std::size_t k = mixture.size();
    std::vector<Reach> reach(k);
    std::vector<double> extent(k);
    for (std::size_t i = 0; i < k; ++i) {
        reach[i] = reach_of(mixture[i], reach_d2);
        extent[i] = reach[i].box_half.maxCoeff();
    }
    // Cells of a quarter of a typical component's reach, but never so small that the widest
    // component covers more than 33 cells a side.
    std::vector<double> sorted = extent;
    std::nth_element(sorted.begin(), sorted.begin() + k / 2, sorted.end());
    const double widest = *std::max_element(extent.begin(), extent.end());
    const double cell = std::max({sorted[k / 2] / 4, widest / 16, 1e-3});
    VoxelMap<std::vector<std::uint32_t>> lists(cell);
    const auto inv = static_cast<float>(1 / cell);
    for (std::size_t i = 0; i < k; ++i) {
        const Eigen::Vector3d& mu = mixture[i].mean;
        const VoxelKey lo = voxel_key((mu - reach[i].box_half).cast<float>(), inv);
        const VoxelKey hi = voxel_key((mu + reach[i].box_half).cast<float>(), inv);
        for (std::int32_t x = lo.x; x <= hi.x; ++x)
            for (std::int32_t y = lo.y; y <= hi.y; ++y)
                for (std::int32_t z = lo.z; z <= hi.z; ++z) {
                    const Eigen::Vector3d q = (Eigen::Vector3d(x, y, z).array() + 0.5) * cell;
                    if (may_meet(reach[i], q, cell / 2))
                        lists[{x, y, z}].push_back(static_cast<std::uint32_t>(i));
                }
    }
    out.cells = VoxelMap<Block>(cell);
    out.cells.reserve(lists.size());
    for (std::size_t c = 0; c < lists.size(); ++c) {
        const Block b{static_cast<std::uint32_t>(out.mx.size()),
                      static_cast<std::uint32_t>(lists.cells()[c].size())};
        for (std::uint32_t i : lists.cells()[c]) out.append(prepared[i]);
        out.cells[lists.keys()[c]] = b;
    }
}

// d2 and log(pi_i phi_i) of x for the components of one block.
void evaluate(const ScoreIndex& ix,
              const Block& b,
              const Eigen::Vector3f& x,
              float* __restrict d2,
              float* __restrict l) {
    const std::uint32_t o = b.begin, n = b.count;
    const float* __restrict mx = &ix.mx[o], * __restrict my = &ix.my[o], * __restrict mz = &ix.mz[o];
    const float* __restrict w00 = &ix.w00[o], * __restrict w10 = &ix.w10[o], * __restrict w11 = &ix.w11[o], * __restrict w20 = &ix.w20[o], * __restrict w21 = &ix.w21[o], * __restrict w22 = &ix.w22[o], * __restrict ls = &ix.log_scale[o];
    const float px = x.x(), py = x.y(), pz = x.z();
    for (std::uint32_t i = 0; i < n; ++i) {
        const float dx = px - mx[i], dy = py - my[i], dz = pz - mz[i];
        const float y0 = w00[i] * dx;
        const float y1 = w10[i] * dx + w11[i] * dy;
        const float y2 = w20[i] * dx + w21[i] * dy + w22[i] * dz;
        d2[i] = y0 * y0 + y1 * y1 + y2 * y2;
        l[i] = ls[i] - 0.5f * d2[i];
    }
}

// The squared Mahalanobis distance to the nearest component that explains x (see the header),
// +inf when none is within reach; d2 and l are scratch of the block's size.
float nearest_explaining(const ScoreIndex& ix,
                         const Block& b,
                         const Eigen::Vector3f& x,
                         float reach,
                         float log_explains,
                         float* d2,
                         float* l) {
    evaluate(ix, b, x, d2, l);
    std::uint32_t n = 0;  // those within reach, packed to the front; the most probable first
    for (std::uint32_t i = 0; i < b.count; ++i)
        if (d2[i] <= reach) {
            d2[n] = d2[i];
            l[n] = l[i];
            if (l[n] > l[0]) {
                std::swap(d2[0], d2[n]);
                std::swap(l[0], l[n]);
            }
            ++n;
        }
    if (n == 0) return std::numeric_limits<float>::infinity();
    const float best = l[0];
    // The most probable component always explains x. Another matters only if it is nearer and
    // within -log_explains nats of it (the log-sum-exp is at least `best`); mostly none is, and
    // then the posteriors need not be normalised at all.
    float nearest = d2[0];
    bool rivals = false;
    for (std::uint32_t i = 1; i < n; ++i) rivals |= d2[i] < nearest && l[i] > best + log_explains;
    if (!rivals) return nearest;
    float sum = 0;
    for (std::uint32_t i = 0; i < n; ++i)
        if (l[i] > best - 27.6f) sum += std::exp(l[i] - best);  // others add below 1e-12
    const float log_total = best + std::log(sum);               // log-sum-exp, as in the E-step
    for (std::uint32_t i = 0; i < n; ++i)
        if (l[i] - log_total > log_explains) nearest = std::min(nearest, d2[i]);
    return nearest;
}

}  // namespace

double threshold_d2(double threshold, bool chi_square) {
    if (!chi_square) return -2 * std::log(1 - threshold);
    double lo = 0, hi = 1;
    while (ndt_sdp::chi_square3_cdf(hi) < threshold) hi *= 2;
    for (int i = 0; i < 100; ++i) {
        const double mid = (lo + hi) / 2;
        (ndt_sdp::chi_square3_cdf(mid) < threshold ? lo : hi) = mid;
    }
    return hi;
}

double reach_for(double threshold_d2) {
    return threshold_d2 + std::max(threshold_d2, 16.0);
}

std::shared_ptr<const ScoreIndex> make_score_index(const Mixture& mixture, double reach_d2) {
    auto ix = std::make_shared<ScoreIndex>();
    ix->reach_d2 = reach_d2;
    std::vector<Prepared> prepared;
    if (mixture.empty() || !prepare(mixture, prepared)) return ix;
    index_components(mixture, prepared, reach_d2, *ix);
    ix->valid = true;
    return ix;
}

double reach_of(const ScoreIndex& index) {
    return index.reach_d2;
}

std::vector<float> difference_probability(const ScoreIndex& ix,
                                          std::span<const Eigen::Vector3f> queries,
                                          const ScoreSettings& settings) {
    std::vector<float> p(queries.size(), std::numeric_limits<float>::quiet_NaN());
    if (!ix.valid) return p;
    std::uint32_t longest = 0;
    for (const Block& b : ix.cells.cells()) longest = std::max(longest, b.count);
    const auto log_explains = static_cast<float>(std::log(1 - settings.explain_probability));
    const auto reach = static_cast<float>(ix.reach_d2);
    const bool chi2 = settings.chi_square;
    parallel_for_chunks(queries.size(), settings.threads, [&](std::size_t begin, std::size_t end) {
        std::vector<float> l(longest), d2(longest);
        // Consecutive points of a scan mostly share a cell: one hash probe per change of cell.
        VoxelKey last{std::numeric_limits<std::int32_t>::min(), 0, 0};
        Block block;
        for (std::size_t t = begin; t < end; ++t) {
            if (!queries[t].allFinite()) continue;
            const VoxelKey key = ix.cells.key_of(queries[t]);
            if (!(key == last)) {
                const Block* found = ix.cells.find(key);
                block = found ? *found : Block{};
                last = key;
            }
            const float d =
                nearest_explaining(ix, block, queries[t], reach, log_explains, d2.data(), l.data());
            // Scores are float: p_diff in float (as ndt-sdp's), one libm call per point.
            p[t] = std::isinf(d) ? 1.0f
                   : chi2        ? ndt_sdp::chi_square3_cdf_float(d)
                                 : 1.0f - std::exp(-0.5f * d);
        }
    });
    return p;
}

}  // namespace mapdiff::gmm
