#pragma once
// Clustering and classification of the occupancy pipeline's change candidates ("Reliable
// Real-time Change Detection and Mapping for 3D LiDARs", Sections III-D and III-E).
//
//   cluster   the candidates of one direction (scan points above the distance threshold, or
//             crossed map voxels above it) grouped by HDBSCAN (hdbscan.hpp) in Cartesian space;
//             HDBSCAN's noise points belong to no cluster. Each cluster gets its box, members
//             and features (occupancy_features.hpp).
//   classify  each cluster static or dynamic, with a score in [0, 1]:
//               min, max, median   the paper's threshold rules T_min, T_max, T_med: the
//                                  cluster's smallest, largest or median D^2 against
//                                  classify_threshold; score D / (D + classify_threshold), so
//                                  the rule's verdict is score > 0.5 and the score grows with D;
//               forest             the random forest (occupancy_forest.hpp) on the features;
//                                  dynamic when its score reaches the model's operating point;
//               none               every cluster dynamic with score 1 (all candidates kept,
//                                  what `mapdiff train` labels).
// The detector then keeps as changes only the members of dynamic clusters.

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/methods/hdbscan.hpp"
#include "mapdiff/methods/occupancy_forest.hpp"

namespace mapdiff::occupancy {

enum class Rule : std::uint8_t { None, Min, Max, Median, Forest };

// "none", "min", "max", "median", "forest"; an error for anything else.
Expected<Rule> parse_rule(const std::string& name);

// Clusters of the candidates (candidate[i] != 0) among `points`, whose D^2 are `d2`; members
// index `points`. Ids are left 0 for the caller to number.
Expected<std::vector<Cluster>> cluster_candidates(std::span<const Eigen::Vector3f> points,
                                                  std::span<const float> d2,
                                                  std::span<const std::uint8_t> candidate,
                                                  const Eigen::Vector3f& sensor,
                                                  bool appearing,
                                                  const hdbscan::Config& config);

// The threshold rules' statistic of a cluster (from its features).
float rule_statistic(const Cluster& cluster, Rule rule);

// Sets score and dynamic of every cluster. `forest` is needed for Rule::Forest only.
Expected<void> classify(std::vector<Cluster>& clusters,
                        Rule rule,
                        double classify_threshold,
                        const Forest* forest);

}  // namespace mapdiff::occupancy
