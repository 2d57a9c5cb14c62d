#pragma once
// Per-cluster features for the occupancy pipeline's cluster classifier ("Reliable Real-time
// Change Detection and Mapping for 3D LiDARs", Section III-E). The paper extracts 32 features
// "based on point distance distribution and cluster appearance" without listing them; it names
// the five that mattered most: median and maximum point distance, vertical point variance, range
// variance in spherical coordinates and the fullest bin of a distance histogram. This file is
// our list of 32 around those five (kFeatureNames gives them in order):
//
//   distances (D^2 of equation 1, per member)
//     0 appearing         1 for scan points that appeared, 0 for map voxels that disappeared
//     1 log_count         log(1 + members)
//     2..8                min, max, mean, median, std, 10th and 90th percentile of D^2
//     9 hist_peak_d2      centre of the fullest of 10 equal bins over log10(D^2) in [1, 5]
//    10 hist_peak_frac    share of members in that bin
//    11 log_mean_d2       mean of log10(D^2), less sensitive to one far point than the mean
//   shape (Cartesian, metres)
//    12..14 extent_x/y/z  box edges;  15 log_volume  log10 of the box volume, padded by 1 cm
//    16 log_density       log10(members / padded volume)
//    17 var_z             vertical variance;  18 var_xy  horizontal variance
//    19..21 eig1..eig3    covariance eigenvalues, largest first, over their sum
//    22 linearity (l1-l2)/l1   23 planarity (l2-l3)/l1   24 scattering l3/l1
//    25 normal_z          |z| of the smallest eigenvector: 1 flat and level (floor-like)
//   spherical (around the sensor)
//    26 range_mean  27 range_var  28 range_min  29 azimuth_span (rad)  30 elevation_span (rad)
//    31 height            centroid z minus sensor z
// Clusters of one member get zero variances and eigen features.

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <span>
#include <string_view>

namespace mapdiff::occupancy {

inline constexpr std::size_t kFeatureCount = 32;
extern const std::array<std::string_view, kFeatureCount> kFeatureNames;

// `points` and `d2` are the members (same length, at least one, all finite); `sensor` in the
// same frame.
std::array<float, kFeatureCount> cluster_features(std::span<const Eigen::Vector3f> points,
                                                  std::span<const float> d2,
                                                  const Eigen::Vector3f& sensor,
                                                  bool appearing);

}  // namespace mapdiff::occupancy
