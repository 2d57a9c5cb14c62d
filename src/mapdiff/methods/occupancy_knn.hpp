#pragma once
// The k-nearest bookkeeping of the distance stage's index (SphericalIndex): the k smallest
// squared distances computed one way, ties broken by id, and a point pruned only where a lower
// bound on its distance lies strictly beyond the k-th found, so that the k nearest of a set do
// not depend on how it is indexed (a culled index and the full one agree).

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <vector>

#include "mapdiff/methods/occupancy_distance.hpp"

namespace mapdiff::occupancy::knn {

// Relative slack on the searches' lower bounds, so that float rounding in a bound can never
// prune a point whose computed distance would have made the k nearest.
constexpr float kBoundSlack = 1e-5f;

// The squared distance as nanoflann's L2_Simple_Adaptor sums it (query minus point, by axis).
inline float distance_sq(const Eigen::Vector3f& q, const Eigen::Vector3f& p) {
    float result = 0.0f;
    for (int i = 0; i < 3; ++i) {
        const float diff = q[i] - p[i];
        result += diff * diff;
    }
    return result;
}

// The order of the k nearest: by distance, equal distances by id.
inline bool before(const SphericalNeighbor& a, const SphericalNeighbor& b) {
    return a.distance_sq < b.distance_sq || (a.distance_sq == b.distance_sq && a.id < b.id);
}

// A pruning bound (a squared distance no point beyond it can beat) excludes only what lies
// strictly farther than the k-th found: a point at exactly that distance may still win on its id.
inline bool beyond(float bound_sq, float worst_sq) {
    return bound_sq * (1 - kBoundSlack) > worst_sq;
}

// The k nearest found so far, closest first, kept in the caller's vector sized k once: no
// allocation and no size bookkeeping in the search loops; the k-th distance (infinite until k
// are found) is cached for the pruning tests.
class Nearest {
  public:
    // hint_sq: an upper bound on the k-th distance (infinity: none); what lies beyond it is
    // never offered, and the pruning uses it until k are found.
    Nearest(std::vector<SphericalNeighbor>& out, std::size_t k, float hint_sq)
        : out_(out), k_(k), worst_sq_(hint_sq) {
        out.resize(k);
        data_ = out.data();
    }
    float worst() const { return worst_sq_; }
    // Insertion into the short sorted list, in the order of `before`.
    void offer(SphericalNeighbor c) {
        if (n_ == k_) {
            if (!before(c, data_[k_ - 1])) return;
            --n_;
        }
        std::size_t j = n_;
        for (; j > 0 && before(c, data_[j - 1]); --j) data_[j] = data_[j - 1];
        data_[j] = c;
        if (++n_ == k_) worst_sq_ = data_[k_ - 1].distance_sq;
    }
    // Leaves the caller's vector holding what was found.
    void finish() { out_.resize(n_); }

  private:
    std::vector<SphericalNeighbor>& out_;
    std::size_t k_;
    SphericalNeighbor* data_ = nullptr;
    std::size_t n_ = 0;
    float worst_sq_;
};

}  // namespace mapdiff::occupancy::knn
