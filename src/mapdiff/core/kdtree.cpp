#include "mapdiff/core/kdtree.hpp"

#include <nanoflann.hpp>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

namespace {

// Only the finite points enter the tree; ids maps tree slots back to input indices.
struct Adaptor {
    std::span<const Eigen::Vector3f> points;
    std::vector<std::uint32_t> ids;
    std::size_t kdtree_get_point_count() const { return ids.size(); }
    float kdtree_get_pt(std::size_t i, std::size_t dim) const { return points[ids[i]][dim]; }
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

}  // namespace

struct KdTree::Impl {
    Adaptor adaptor;
    std::unique_ptr<Tree> tree;
};

KdTree::KdTree(std::span<const Eigen::Vector3f> points, int leaf_size)
    : impl_(std::make_unique<Impl>()) {
    impl_->adaptor.points = points;
    impl_->adaptor.ids.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        if (is_finite(points[i])) impl_->adaptor.ids.push_back(static_cast<std::uint32_t>(i));
    impl_->tree = std::make_unique<Tree>(
        3, impl_->adaptor,
        nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_size)));
    if (!impl_->adaptor.ids.empty()) impl_->tree->buildIndex();
}

KdTree::~KdTree() = default;
KdTree::KdTree(KdTree&&) noexcept = default;
KdTree& KdTree::operator=(KdTree&&) noexcept = default;

std::size_t KdTree::size() const {
    return impl_->adaptor.ids.size();
}

Neighbor KdTree::nearest(const Eigen::Vector3f& query, float max_distance) const {
    if (size() == 0) return {};
    const float r2 =
        std::isinf(max_distance) ? std::numeric_limits<float>::max() : max_distance * max_distance;
    NearestWithin result(r2);
    impl_->tree->findNeighbors(result, query.data(), nanoflann::SearchParams());
    if (result.best() == NearestWithin::kNone) return {};
    return {impl_->adaptor.ids[result.best()], result.best_dist()};
}

void KdTree::knn(const Eigen::Vector3f& query, std::size_t k, std::vector<Neighbor>& out) const {
    out.clear();
    if (size() == 0 || k == 0) return;
    k = std::min(k, size());
    std::vector<std::uint32_t> idx(k);
    std::vector<float> d2(k);
    const std::size_t found = impl_->tree->knnSearch(query.data(), k, idx.data(), d2.data());
    for (std::size_t i = 0; i < found; ++i) out.push_back({impl_->adaptor.ids[idx[i]], d2[i]});
}

void KdTree::radius(const Eigen::Vector3f& query, float radius, std::vector<Neighbor>& out) const {
    out.clear();
    if (size() == 0) return;
    std::vector<std::pair<std::uint32_t, float>> matches;
    nanoflann::SearchParams params;
    params.sorted = true;
    impl_->tree->radiusSearch(query.data(), radius * radius, matches, params);
    out.reserve(matches.size());
    for (const auto& [i, d2] : matches) out.push_back({impl_->adaptor.ids[i], d2});
}

}  // namespace mapdiff
