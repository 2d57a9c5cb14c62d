#pragma once
// Nearest-neighbour, k-nearest and radius search, through nanoflann. The tree keeps its own copy
// of the finite points, sorted in Morton order for cache locality, so the span may change or go
// away after construction.

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

namespace mapdiff {

struct Neighbor {
    std::int64_t index = -1;  // -1: none found within the search radius
    float distance_sq = std::numeric_limits<float>::infinity();
};

class KdTree {
  public:
    // Non-finite points are skipped (never returned). The spatial sort runs on up to `threads`
    // threads (0: all cores); the tree is the same for any thread count.
    explicit KdTree(std::span<const Eigen::Vector3f> points, int leaf_size = 16, int threads = 0);
    ~KdTree();
    KdTree(KdTree&&) noexcept;
    KdTree& operator=(KdTree&&) noexcept;

    std::size_t size() const;
    // The nearest point closer than max_distance (exclusive), or index -1.
    Neighbor nearest(const Eigen::Vector3f& query,
                     float max_distance = std::numeric_limits<float>::infinity()) const;
    // nearest() for every query (an index of -1 for non-finite ones), on up to `threads` threads.
    // Faster than a loop over nearest(): queries run in spatial order, each starting from the
    // previous one's answer. Distances do not depend on the thread count; among points at exactly
    // the same distance, which index is returned may.
    void nearest_all(std::span<const Eigen::Vector3f> queries,
                     float max_distance,
                     std::span<Neighbor> out,
                     int threads = 0) const;
    // The k nearest points, closest first (fewer when the cloud is smaller).
    void knn(const Eigen::Vector3f& query, std::size_t k, std::vector<Neighbor>& out) const;
    // Every point closer than radius, closest first.
    void radius(const Eigen::Vector3f& query, float radius, std::vector<Neighbor>& out) const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace mapdiff
