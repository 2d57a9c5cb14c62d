#pragma once
// Change mapping over a sortie for `mapdiff sequence` and mapdiff_node (change_map.hpp, the
// paper's Section III-F): each scan's dynamic clusters are added to the change map, and the
// clusters it confirms (old or new) are reported at once, one line each, while the sequence runs.
// The members of every mapped cluster are kept (world-frame points: scan points for appearing
// clusters, map voxel centres for disappearing ones) so the confirmed changes can be given as a
// cloud. Memory for long runs: a disappearing cluster keeps the indices of its voxels in the
// model's centres (4 bytes a member, not a 12-byte copy) while the detector shares them
// (occupancy does), and a retired cluster (change_map::Config::retire_after_scans) drops its
// members; the cloud is the same either way.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/change_map.hpp"
#include "mapdiff/methods/detector.hpp"

namespace mapdiff {

// "support", "fringe" or "candidate".
const char* status_name(change_map::Status s);
bool is_confirmed(const change_map::Cluster& c);

// The change-mapping settings a detector implies when none are given: for occupancy's forest,
// the evidence minimum and presence limit its operating point was chosen with (saved in the
// model file), else the paper's rule (0 and 1: both off).
struct MappingDefaults {
    double evidence_min = 0.0;
    double max_seen_in_place = 1.0;
};
Expected<MappingDefaults> mapping_defaults(const Detector& detector);
// Change mapping's settings for `detector`: n_overlap and the retiring window as given, and the
// evidence minimum and presence limit given, each taken from mapping_defaults when negative;
// change_map::validate's message when they are out of range (n_overlap below 1, a presence limit
// above 1, a negative window).
Expected<change_map::Config> mapping_config(const Detector& detector,
                                            int n_overlap,
                                            double evidence_min,
                                            double max_seen_in_place,
                                            int retire_after_scans);

class ChangeTracker {
  public:
    ChangeTracker(const change_map::Config& config, const Eigen::Vector3d& origin)
        : config_(config), origin_(origin) {}

    // One scan's result (`aligned`: the scan in the reference frame and origin, as detected).
    std::vector<change_map::Confirmation> add(const ChangeResult& result,
                                              const PointCloud& aligned);
    // "scan 12: appearing change confirmed (support): box [x y z]..[x y z] m, 140 points, score
    // 0.91"
    std::string describe(const change_map::Confirmation& c, std::size_t now) const;
    std::size_t confirmed() const;
    // The members of every confirmed cluster: fields change (1), gone (1 disappearing), scan,
    // cluster (its index in the change map).
    PointCloud cloud() const;
    const change_map::ChangeMap& map() const { return map_; }
    // Members held now: points copied and voxel indices kept (for the memory figures).
    std::size_t member_points() const;
    std::size_t member_indices() const;

  private:
    change_map::Config config_;
    Eigen::Vector3d origin_;
    change_map::ChangeMap map_;
    // Per map cluster, one of the two: its members relative to origin, or (disappearing, while
    // the detector shares its centres) their indices in reference_.
    std::vector<std::vector<Eigen::Vector3f>> members_;
    std::vector<std::vector<std::uint32_t>> member_indices_;
    SharedPoints reference_;  // the first shared centres seen
};

}  // namespace mapdiff
