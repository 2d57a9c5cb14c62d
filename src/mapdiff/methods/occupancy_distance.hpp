#pragma once
// The distance stage of the occupancy method (the TRADR paper, Section III-C).
//
// Every point is put in spherical coordinates around the sensor: s = (range, azimuth,
// elevation), azimuth and elevation in radians about the reference frame's axes (z up) at the
// sensor's position, so a camera looking ahead sees its points near elevation 0, away from the
// poles. One constant covariance Sigma = diag(sigma_r^2, sigma_az^2, sigma_el^2) describes the
// reading's noise (the paper: constant in spherical coordinates when range noise is additive).
// One change to the paper: azimuth is measured as the arc azimuth * cos(elevation), so that a
// beam direction error of sigma_az means the same in every direction. With azimuth itself, points
// right above or below the sensor (a ceiling, the floor under a camera) that are centimetres
// apart differ by up to pi in azimuth and look changed; for a spinning LiDAR (+-15 deg) the two
// differ by under 4 %. The voxel correction's d / r (below) is exactly that arc's extent.
// Dividing each coordinate by its sigma ("whitened") makes the squared Mahalanobis distance the
// squared Euclidean one, so a kd-tree over whitened points finds the exact minimiser of
//     D^2(p, S') = min_{p' in S'} (p - p')^T Sigma^-1 (p - p')          (equation 1)
// among its k nearest candidates.
//
// Algorithm 2 (voxelisation correction): the map's points are voxel centres, so the distance to
// a voxel is reduced by the centre-to-boundary distance. The voxel's half extent in spherical
// coordinates around a point at range r is p_corr = (d, d / r, d / r) with d = resolution / 2;
// along the unit difference direction u the boundary lies h = sum_i |u_i| p_corr_i from the
// centre, and the corrected difference is p_diff (1 - h / |p_diff|), zero when |p_diff| <= h.
// We apply it in whitened coordinates (p_corr divided by the sigmas too), where |.| is the
// Mahalanobis length; the extracted text mixes metres and radians in one norm, which makes the
// correction depend on units. The extraction's "arg max" over the neighbours is read as arg min:
// equation 1 is a minimum, and the farthest neighbour would make k change the result.
//
// Azimuth wraps at +-pi: points within `seam_margin_rad` of the seam are also indexed shifted by
// -+2 pi, so neighbours across it are found.
//
// The index is rebuilt for every scan (it depends on the sensor position), so it is built in
// linear time: a grid over (azimuth arc, elevation) in whitened units, each cell's points sorted
// by whitened range. k-NN searches rings of cells outwards from the query's cell, each cell from
// the query's range outwards, until nothing nearer than the k-th found can be left; it returns
// the k smallest squared distances, computed as a kd-tree (nanoflann's L2) computes them, so the
// neighbours are those a kd-tree finds (tests/test_occupancy_fast.cpp). A search may start from
// an upper bound on the k-th distance: the queries come in an order where neighbours are close
// (map voxels by key, scan points by beam), so the largest distance of the previous query's k
// neighbours bounds the next one's tightly, and cells and range windows are cut by it at once.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "mapdiff/methods/occupancy_atan.hpp"

namespace mapdiff::occupancy {

namespace knn {
class Nearest;
}

struct SphericalNoise {
    double sigma_range_m = 0.05;
    double sigma_azimuth_rad = 0.0087;    // 0.5 deg
    double sigma_elevation_rad = 0.0087;  // 0.5 deg
};

// hypotf as glibc (2.35 and later) computes it for finite arguments: the sum of squares in
// double, rounded once, bit for bit the library's (tests/test_occupancy_fast.cpp). Inline, it
// saves the call on every whitened point; non-finite arguments go to the library.
inline float hypot_float(float x, float y) {
    if (!std::isfinite(x) || !std::isfinite(y)) return std::hypot(x, y);
    const double xd = x, yd = y;
    return static_cast<float>(std::sqrt(xd * xd + yd * yd));
}

// (range, azimuth, elevation) of p - sensor; hypot and atan2 as libm computes them, inline.
inline Eigen::Vector3f to_spherical(const Eigen::Vector3f& p, const Eigen::Vector3f& sensor) {
    const Eigen::Vector3f d = p - sensor;
    const float horizontal = hypot_float(d.x(), d.y());
    return {d.norm(), atan2_float(d.y(), d.x()), atan2_float(d.z(), horizontal)};
}

// (range / sigma_r, azimuth cos(elevation) / sigma_az, elevation / sigma_el), given
// cos(elevation) (a point and its seam copy share it).
inline Eigen::Vector3f whiten(const Eigen::Vector3f& s,
                              float cos_elevation,
                              const SphericalNoise& n) {
    return {s.x() / static_cast<float>(n.sigma_range_m),
            s.y() * cos_elevation / static_cast<float>(n.sigma_azimuth_rad),
            s.z() / static_cast<float>(n.sigma_elevation_rad)};
}
inline Eigen::Vector3f whiten(const Eigen::Vector3f& s, const SphericalNoise& n) {
    return whiten(s, std::cos(s.z()), n);
}

// Algorithm 2 for one query at range `range_m`: p_corr, the whitened half extent along range,
// azimuth and elevation of a voxel of half edge `half_voxel_m` there, computed once and applied
// to each of the query's neighbours (four of its five divisions a neighbour were the same).
class VoxelCorrection {
  public:
    VoxelCorrection(float range_m, float half_voxel_m, const SphericalNoise& n)
        : on_(!(half_voxel_m <= 0.0f)) {
        if (!on_) return;
        const float angular = half_voxel_m / std::max(range_m, half_voxel_m);
        corr_ = {half_voxel_m / static_cast<float>(n.sigma_range_m),
                 angular / static_cast<float>(n.sigma_azimuth_rad),
                 angular / static_cast<float>(n.sigma_elevation_rad)};
    }
    // The squared Mahalanobis distance left of the whitened difference `diff` once the
    // centre-to-boundary distance is taken off (|diff|^2 with the correction off).
    float distance_sq(const Eigen::Vector3f& diff) const {
        const float length_sq = diff.squaredNorm();
        if (!on_ || length_sq == 0.0f) return length_sq;
        const float length = std::sqrt(length_sq);
        const float h = diff.cwiseAbs().dot(corr_) / length;  // centre to boundary along diff
        const float left = std::max(0.0f, length - h);
        return left * left;
    }

  private:
    bool on_;
    Eigen::Vector3f corr_ = Eigen::Vector3f::Zero();
};

// Algorithm 2: the squared Mahalanobis distance left of the whitened difference `diff` once the
// centre-to-boundary distance of a voxel of half edge `half_voxel_m` at range `range_m` is taken
// off. half_voxel_m = 0 gives |diff|^2.
inline float corrected_distance_sq(const Eigen::Vector3f& diff,
                                   float range_m,
                                   float half_voxel_m,
                                   const SphericalNoise& n) {
    return VoxelCorrection(range_m, half_voxel_m, n).distance_sq(diff);
}

struct SphericalNeighbor {
    std::uint32_t index = 0;  // into SphericalIndex::whitened()
    std::uint32_t id = 0;     // SphericalIndex::id(index)
    float distance_sq = 0.0f;
};

// A point set in whitened spherical coordinates around one sensor, for k-NN queries.
// Each indexed point has an id: 2 i for input point i, 2 i + 1 for its seam copy (so at most
// 2^31 input points). The k nearest are the k smallest by (distance, id): a set's k nearest do
// not depend on the grid it was indexed with, which is what lets a culled index stand in for the
// full one (culled_distances).
class SphericalIndex {
  public:
    SphericalIndex(std::span<const Eigen::Vector3f> points,
                   const Eigen::Vector3f& sensor,
                   const SphericalNoise& noise,
                   double seam_margin_rad,
                   int threads);
    // Points already whitened (seam copies included), with their ids.
    SphericalIndex(const std::vector<Eigen::Vector3f>& whitened,
                   const std::vector<std::uint32_t>& ids);
    std::size_t size() const { return whitened_.size(); }
    // The indexed points (with the seam duplicates), in the index's own order.
    const Eigen::Vector3f& whitened(std::size_t i) const { return whitened_[i]; }
    std::uint32_t id(std::size_t i) const { return ids_[i]; }
    // The min(k, size()) points nearest to the whitened query, closest first (by distance, then
    // id), into `out` (reused: a loop of queries allocates nothing).
    // hint_sq, when given, must be at least the k-th smallest squared distance (e.g. the largest
    // of k indexed points' distances to the query): the search then prunes with it from the
    // start; the result is the same.
    void knn(const Eigen::Vector3f& query,
             std::size_t k,
             std::vector<SphericalNeighbor>& out,
             float hint_sq = std::numeric_limits<float>::infinity()) const;

  private:
    // Cells of `cell` whitened units over (azimuth arc, elevation), u fastest.
    struct Grid {
        float lo_u = 0, lo_e = 0, cell = 1, inv_cell = 1;
        std::int32_t nu = 0, ne = 0;
        std::vector<std::uint32_t> start;  // first point of each cell, then one past the last
    };
    void build(const std::vector<Eigen::Vector3f>& all, const std::vector<std::uint32_t>& ids);
    float cell_gap_sq(std::int32_t iu, std::int32_t ie, const Eigen::Vector3f& query) const;
    // knn with a finite hint: only the cells within the hint's root of the query, nearest
    // first; false (nothing searched) if the hint is infinite or spans too many cells.
    bool search_within(const Eigen::Vector3f& query, float hint_sq, knn::Nearest& best) const;
    void search_cell(std::size_t cell,
                     float gap_sq,
                     const Eigen::Vector3f& query,
                     knn::Nearest& best) const;

    std::vector<Eigen::Vector3f> whitened_;  // with the seam duplicates, by cell, then range
    std::vector<float> ranges_;              // whitened_[i].x(), for the searches by range
    std::vector<std::uint32_t> ids_;         // in whitened_'s order
    Grid grid_;
};

// Consecutive set points [begin, end) that all lie in the box [lo, hi] (one map block's voxels,
// say): culled_distances tests such a run whole.
struct SetGroup {
    std::uint32_t begin = 0, end = 0;
    Eigen::Vector3f lo = Eigen::Vector3f::Zero(), hi = Eigen::Vector3f::Zero();
};

struct DistanceConfig {
    SphericalNoise noise;
    int k = 4;                   // candidates per query for Algorithm 2
    float half_voxel_m = 0.0f;   // resolution / 2 (0: no correction)
    float empty_score = 1.0e6f;  // D^2 when the indexed set is empty
    // culled_distances: set points farther than this (whitened units, i.e. sigmas) outside the
    // queries' box of whitened range and elevation, and runs of set points (set_groups) at
    // least this far from every query, are left out of the index. The scores do not depend on
    // it (its cost on the goal case: docs/benchmarks.md, Round 8).
    float cull_margin = 4.0f;
    // culled_distances: only the set points within this distance of the sensor (m; the test
    // (p - sensor).squaredNorm() <= reach^2 in float) are the set, as if the caller had copied
    // them out in order (the scores are the same); infinity: all.
    float set_reach_m = std::numeric_limits<float>::infinity();
    // culled_distances: runs of set points with boxes that hold them (in order, not overlapping;
    // they need not cover the set), e.g. runs_by_block's; empty: runs of 64 points, boxed on
    // every call.
    std::span<const SetGroup> set_groups;
};

// Algorithm 1: D^2 from each query point (model frame) to the indexed set, with the voxel
// correction; 0 where observed[i] == 0 ("unobserved means no change") and NaN for non-finite
// queries. Parallel over queries; independent of the thread count.
std::vector<float> distances(const SphericalIndex& set,
                             std::span<const Eigen::Vector3f> queries,
                             std::span<const std::uint8_t> observed,
                             const Eigen::Vector3f& sensor,
                             const DistanceConfig& config,
                             int threads);

// What culled_distances did: the set points indexed, and the queries the culled index alone
// could not decide (a left-out point might have been among their k nearest).
struct CullStats {
    std::size_t set_points = 0;
    std::size_t indexed = 0;         // set points in the culled index
    std::size_t grouped_out = 0;     // set points left out with their group, untested
    std::size_t queries = 0;         // observed, finite queries
    std::size_t fallback = 0;        // of them not decided by the culled index alone
    std::size_t indexed_second = 0;  // set points in the second index, around those
    bool full_index = false;         // the fallback queries went to the full index instead
};

// distances(SphericalIndex(set, sensor, noise, seam_margin_rad), queries, ...), bit for bit,
// without whitening the whole set. Two cuts leave set points out of the index:
//  - by group (occupancy_cull.hpp): the set comes in runs (config.set_groups, e.g. the map's
//    blocks; else runs of 64), each with a box; a run whose box's whitened bounds are at least
//    cull_margin from every observed query (QueryCells over cubes of the queries) is left out
//    untested. A run whose bounds lie inside the box below and within reach skips the per-point
//    tests;
//  - by box: the observed queries span a box in whitened range and elevation; set points more
//    than cull_margin outside it are left out, found with a tangent test on their elevation (no
//    atan2) and their range.
// Runs are left out only where that leaves out a quarter of the set (else every query's bound
// would drop to the margin for little). So a left-out point p is, for a query q, at least
// min(g(q), cull_margin) away (g: q's distance to the widened box's faces, as the whitened
// distance is at least the range and the elevation differences; no runs left out: g(q) alone),
// and where q's k-th nearest in the culled index is nearer than that, q's k nearest are the full
// set's. For the queries left (a new object far from any map surface, a query at the box's edge),
// the left-out points within their k-th distance found (runs clear of them by it left out again,
// QueryCells by classes of that distance) are indexed in a second pass and the k nearest of both
// merged; the full index is built only should one of them have found fewer than k.
std::vector<float> culled_distances(std::span<const Eigen::Vector3f> set,
                                    std::span<const Eigen::Vector3f> queries,
                                    std::span<const std::uint8_t> observed,
                                    const Eigen::Vector3f& sensor,
                                    const DistanceConfig& config,
                                    double seam_margin_rad,
                                    int threads,
                                    CullStats* stats = nullptr);

}  // namespace mapdiff::occupancy
