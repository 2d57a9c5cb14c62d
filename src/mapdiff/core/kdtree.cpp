#include "mapdiff/core/kdtree.hpp"

#include <tbb/parallel_sort.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>
#include <nanoflann.hpp>
#include <numeric>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

namespace {

// 63-bit Morton code (21 bits per axis) of p inside the box [lo, lo + extent]. Points and queries
// taken in this order are spatially coherent: consecutive ones touch the same tree leaves, which
// is what makes a batch of searches cache-friendly.
std::uint64_t spread_bits(std::uint64_t v) {
    v &= 0x1fffff;
    v = (v | v << 32) & 0x1f00000000ffffULL;
    v = (v | v << 16) & 0x1f0000ff0000ffULL;
    v = (v | v << 8) & 0x100f00f00f00f00fULL;
    v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
    v = (v | v << 2) & 0x1249249249249249ULL;
    return v;
}

struct MortonFrame {
    Eigen::Vector3f lo = Eigen::Vector3f::Zero();
    Eigen::Vector3f scale = Eigen::Vector3f::Ones();

    explicit MortonFrame(std::span<const Eigen::Vector3f> points) {
        Eigen::Vector3f hi = Eigen::Vector3f::Constant(-std::numeric_limits<float>::max());
        lo = -hi;
        for (const auto& p : points)
            if (is_finite(p)) {
                lo = lo.cwiseMin(p);
                hi = hi.cwiseMax(p);
            }
        const Eigen::Vector3f extent = (hi - lo).cwiseMax(1e-6f);
        scale = Eigen::Vector3f::Constant(2097151.0f).cwiseQuotient(extent);
    }
    std::uint64_t code(const Eigen::Vector3f& p) const {
        const Eigen::Vector3f c =
            ((p - lo).cwiseProduct(scale)).cwiseMax(0.0f).cwiseMin(2097151.0f);
        return spread_bits(static_cast<std::uint64_t>(c.x())) |
               spread_bits(static_cast<std::uint64_t>(c.y())) << 1 |
               spread_bits(static_cast<std::uint64_t>(c.z())) << 2;
    }
};

// Indices of the finite points, in Morton order.
std::vector<std::uint32_t> morton_order(std::span<const Eigen::Vector3f> points, int threads) {
    const MortonFrame frame(points);
    std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
    keyed.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        if (is_finite(points[i]))
            keyed.emplace_back(frame.code(points[i]), static_cast<std::uint32_t>(i));
    tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
    arena.execute([&] { tbb::parallel_sort(keyed.begin(), keyed.end()); });
    std::vector<std::uint32_t> order(keyed.size());
    for (std::size_t i = 0; i < keyed.size(); ++i) order[i] = keyed[i].second;
    return order;
}

// nanoflann reads the points through this adaptor.
struct Adaptor {
    const std::vector<Eigen::Vector3f>* points;
    std::size_t kdtree_get_point_count() const { return points->size(); }
    float kdtree_get_pt(std::size_t i, std::size_t dim) const { return (*points)[i][dim]; }
    template <class BBox>
    bool kdtree_get_bbox(BBox&) const {
        return false;
    }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, Adaptor>,
                                                 Adaptor,
                                                 3,
                                                 std::uint32_t>;

// Keeps only the closest point and shrinks the search ball as it goes; starting from a finite
// radius prunes most of the tree when the answer is "nothing near".
class NearestWithin {
  public:
    explicit NearestWithin(float max_distance_sq) : best_dist_(max_distance_sq) {}
    void init() {}
    std::size_t size() const { return best_ != kNone; }
    bool full() const { return true; }
    bool addPoint(float dist, std::uint32_t index) {
        if (dist < best_dist_) {
            best_dist_ = dist;
            best_ = index;
        }
        return true;
    }
    float worstDist() const { return best_dist_; }
    std::uint32_t best() const { return best_; }
    float best_dist() const { return best_dist_; }
    static constexpr std::uint32_t kNone = std::numeric_limits<std::uint32_t>::max();

  private:
    float best_dist_;
    std::uint32_t best_ = kNone;
};

float squared_radius(float max_distance) {
    return std::isinf(max_distance) ? std::numeric_limits<float>::max()
                                    : max_distance * max_distance;
}

}  // namespace

struct KdTree::Impl {
    std::vector<Eigen::Vector3f> points;  // the finite points, in Morton order
    std::vector<std::uint32_t> ids;       // input index of each of them
    Adaptor adaptor{&points};
    std::unique_ptr<Tree> tree;

    // Nearest of slot indices, within sqrt(bound_sq) (exclusive).
    NearestWithin search(const Eigen::Vector3f& q, float bound_sq) const {
        NearestWithin result(bound_sq);
        tree->findNeighbors(result, q.data(), nanoflann::SearchParams());
        return result;
    }
};

KdTree::KdTree(std::span<const Eigen::Vector3f> points, int leaf_size, int threads)
    : impl_(std::make_unique<Impl>()) {
    impl_->ids = morton_order(points, threads);
    impl_->points.reserve(impl_->ids.size());
    for (std::uint32_t i : impl_->ids) impl_->points.push_back(points[i]);
    impl_->tree = std::make_unique<Tree>(
        3, impl_->adaptor,
        nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_size)));
    if (!impl_->points.empty()) impl_->tree->buildIndex();
}

KdTree::~KdTree() = default;
KdTree::KdTree(KdTree&&) noexcept = default;
KdTree& KdTree::operator=(KdTree&&) noexcept = default;

std::size_t KdTree::size() const {
    return impl_->points.size();
}

Neighbor KdTree::nearest(const Eigen::Vector3f& query, float max_distance) const {
    if (size() == 0) return {};
    const NearestWithin r = impl_->search(query, squared_radius(max_distance));
    if (r.best() == NearestWithin::kNone) return {};
    return {impl_->ids[r.best()], r.best_dist()};
}

void KdTree::nearest_all(std::span<const Eigen::Vector3f> queries,
                         float max_distance,
                         std::span<Neighbor> out,
                         int threads) const {
    std::fill(out.begin(), out.end(), Neighbor{});
    if (size() == 0) return;
    const std::vector<std::uint32_t> order = morton_order(queries, threads);
    const float limit_sq = squared_radius(max_distance);
    parallel_for_chunks(
        order.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            std::uint32_t previous = NearestWithin::kNone;
            for (std::size_t k = begin; k < end; ++k) {
                const Eigen::Vector3f& q = queries[order[k]];
                // The previous query's answer bounds this one's: the search starts from a small
                // ball instead of the whole radius. The factor keeps that point itself inside the
                // (exclusive) ball despite rounding.
                float bound_sq = limit_sq;
                if (previous != NearestWithin::kNone)
                    bound_sq = std::min(
                        limit_sq, (impl_->points[previous] - q).squaredNorm() * 1.0001f + 1e-12f);
                const NearestWithin r = impl_->search(q, bound_sq);
                if (r.best() == NearestWithin::kNone || !(r.best_dist() < limit_sq)) continue;
                previous = r.best();
                out[order[k]] = {impl_->ids[r.best()], r.best_dist()};
            }
        },
        512);
}

void KdTree::knn(const Eigen::Vector3f& query, std::size_t k, std::vector<Neighbor>& out) const {
    out.clear();
    if (size() == 0 || k == 0) return;
    k = std::min(k, size());
    std::vector<std::uint32_t> idx(k);
    std::vector<float> d2(k);
    const std::size_t found = impl_->tree->knnSearch(query.data(), k, idx.data(), d2.data());
    for (std::size_t i = 0; i < found; ++i) out.push_back({impl_->ids[idx[i]], d2[i]});
}

void KdTree::radius(const Eigen::Vector3f& query, float radius, std::vector<Neighbor>& out) const {
    out.clear();
    if (size() == 0) return;
    std::vector<std::pair<std::uint32_t, float>> matches;
    nanoflann::SearchParams params;
    params.sorted = true;
    impl_->tree->radiusSearch(query.data(), radius * radius, matches, params);
    out.reserve(matches.size());
    for (const auto& [i, d2] : matches) out.push_back({impl_->ids[i], d2});
}

}  // namespace mapdiff
