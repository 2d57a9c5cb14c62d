#pragma once
// Localisation from a large initial error: a particle filter over poses near the initial one,
// each weighted by the scan's NDT likelihood in the reference (Katsura et al. 2019, section III,
// with the NDT score of Magnusson 2009 eq. 6.9 as the similarity). Particles spread over x, y and
// yaw (z, roll and pitch a little); each iteration weighs, resamples and diffuses them with
// shrinking noise. The tempering of the weights adapts so that half the particles survive
// (annealed particle filter, Deutscher et al. 2000).

#include <Eigen/Geometry>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/ndt_registration.hpp"

namespace mapdiff::align {

struct PfOutcome {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // the best particle seen
    double score = 0.0;
    int iterations = 0;
};

PfOutcome particle_filter(const NdtLevel& level,
                          const std::vector<Eigen::Vector3f>& scan_points,
                          const Eigen::Isometry3d& initial,
                          const AlignConfig& cfg,
                          int threads);

}  // namespace mapdiff::align
