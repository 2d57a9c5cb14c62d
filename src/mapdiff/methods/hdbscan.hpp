#pragma once
// HDBSCAN* (Campello, Moulavi, Sander 2013, "Density-Based Clustering Based on Hierarchical
// Density Estimates"), written from the paper for the occupancy pipeline, which clusters change
// candidates per scan ("Reliable Real-time Change Detection and Mapping for 3D LiDARs", III-D).
//
// Stages, each a free function so tests can check them one by one:
//   1. core_distances: d_core(p), the distance from p to its min_samples-nearest neighbour,
//      counting p itself (the paper defines it "including x_p"; the reference hdbscan library
//      does the same): min_samples = 1 gives d_core = 0, i.e. single linkage.
//   2. mutual_reachability_mst: an exact minimum spanning tree of the complete graph weighted by
//      the mutual reachability distance d_mreach(a, b) = max(d_core(a), d_core(b), d(a, b))
//      the paper's transformed space, by Boruvka over a kd-tree: O(n) memory, never the n^2 matrix.
//   3. condense: the HDBSCAN* hierarchy simplified with min_cluster_size (the paper's m_clSize):
//      edges are removed from the tree in decreasing weight, ties at once; a component smaller
//      than min_cluster_size is noise, so a cluster that loses such pieces shrinks, and only a
//      split into two or more big components gives new clusters. Records each cluster's birth
//      lambda = 1 / epsilon and its stability S(C) = sum over p in C of (lambda_max(p, C) -
//      lambda_min(C)), the paper's
//      relative excess of mass.
//   4. extract: excess-of-mass selection (the paper's optimisation of total stability, solved
//      bottom-up: keep C when S(C) is at least the sum of the best selections below it), or the
//      leaves of the condensed tree; labels, -1 for noise, and membership probabilities.
//
// Because equal weights are removed at once, labels depend only on the points, not on which of
// several equally light spanning trees was found nor on the input order. Lambda is 1/0 = +inf
// where the mutual reachability distance is 0 (min_samples or more identical points), so a
// stability may be +inf; it is never NaN.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff::hdbscan {

enum class Selection : std::uint8_t {
    ExcessOfMass,  // the paper's stability optimisation (FOSC)
    Leaf           // the leaves of the condensed tree: finer, more homogeneous clusters
};

struct Config {
    int min_cluster_size = 10;  // m_clSize: smaller components are noise (>= 2)
    int min_samples = 0;        // m_pts, counting the point itself; 0: same as min_cluster_size
    Selection selection = Selection::ExcessOfMass;
    // The whole data set may be the one cluster. Its members are then the points still in it
    // when it vanishes (the reference library's rule); the others are noise.
    bool allow_single_cluster = false;
    int threads = 1;  // for the core distances only (0: all cores); results do not depend on it
};

// One edge of the mutual-reachability minimum spanning tree.
struct MstEdge {
    std::uint32_t a = 0;
    std::uint32_t b = 0;
    double distance = 0.0;  // mutual reachability distance, metres
};

// The condensed cluster tree. Cluster 0 is the root (all points, birth lambda 0); a child is
// always created after its parent, so its id is larger.
struct CondensedTree {
    std::vector<std::int32_t> parent;         // per cluster, -1 for the root
    std::vector<double> birth_lambda;         // per cluster: 1 / the distance at which it appeared
    std::vector<double> death_lambda;         // per cluster: 1 / the distance at which it ended
    std::vector<double> stability;            // per cluster: sum of (lambda_p - birth)
    std::vector<std::int32_t> point_cluster;  // per point: the last cluster it was in
    std::vector<double> point_lambda;         // per point: lambda at which it left that cluster
};

struct Result {
    std::vector<std::int32_t> labels;  // per input point, 0..cluster_count-1, -1 noise
    std::vector<float> probabilities;  // per point: lambda_p / max lambda of its cluster; 0 noise
    std::vector<double> stabilities;   // per label
    std::int32_t cluster_count = 0;
};

// "" when valid, else one line naming the parameter.
std::string validate(const Config& config);

// Stage 1: per point, in metres. min_samples is clamped to the point count.
std::vector<double> core_distances(std::span<const Eigen::Vector3f> points,
                                   int min_samples,
                                   int threads = 1);

// Stage 2: n - 1 edges (none for n < 2), in the order Boruvka found them. Points must be finite.
std::vector<MstEdge> mutual_reachability_mst(std::span<const Eigen::Vector3f> points,
                                             std::span<const double> core_distances);

// Stages 1 and 2 as cluster() runs them: one tree, and the k-NN pass's neighbours spare some of
// the tree searches. The same edges, in the same order, as the two calls above.
std::vector<MstEdge> mutual_reachability_mst(std::span<const Eigen::Vector3f> points,
                                             int min_samples,
                                             int threads = 1);

// Stage 3: from any minimum spanning tree of n points (edges in any order).
CondensedTree condense(std::size_t n, std::span<const MstEdge> mst, int min_cluster_size);

// Stage 4. Labels are numbered by the smallest point index in each cluster.
Result extract(const CondensedTree& tree, const Config& config);

// All four stages. Non-finite points are noise and take no part. Empty input gives an empty
// result; an invalid config gives an error.
Expected<Result> cluster(std::span<const Eigen::Vector3f> points, const Config& config);

}  // namespace mapdiff::hdbscan
