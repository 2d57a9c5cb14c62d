#pragma once
// Nearest-neighbour and radius search over a span of points, through nanoflann. The tree never
// owns the points: they must outlive it and stay unchanged.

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
    // Non-finite points are skipped (never returned).
    explicit KdTree(std::span<const Eigen::Vector3f> points, int leaf_size = 16);
    ~KdTree();
    KdTree(KdTree&&) noexcept;
    KdTree& operator=(KdTree&&) noexcept;

    std::size_t size() const;
    // The nearest point closer than max_distance (exclusive), or index -1.
    Neighbor nearest(const Eigen::Vector3f& query,
                     float max_distance = std::numeric_limits<float>::infinity()) const;
    // The k nearest points, closest first (fewer when the cloud is smaller).
    void knn(const Eigen::Vector3f& query, std::size_t k, std::vector<Neighbor>& out) const;
    // Every point closer than radius, closest first.
    void radius(const Eigen::Vector3f& query, float radius, std::vector<Neighbor>& out) const;

  private:
    struct Impl;
    std::unique_ptr<Impl> impl_;
};

}  // namespace mapdiff
