#pragma once
// Change mapping over a sortie ("Reliable Real-time Change Detection and Mapping for 3D LiDARs",
// Section III-F): the clusters of every scan are kept with their axis-aligned boxes in the world
// frame, and a cluster is confirmed as a change once it is seen again at the same place.
//
// With V_i the volume of cluster i's box and V_ij that of its intersection with cluster j's box
// (Equations 2 and 3), cluster j supports cluster i when both are of the same kind (appearing or
// disappearing), come from different scans, and
//     V_ij / V_i > 1 - score_i                                        (Equation 4)
// so a confident cluster needs little overlap and a doubtful one nearly full cover; score 0 is
// never confirmed. Cluster i becomes a support cluster, a change, when supports from n_overlap
// other scans exist. Readings we chose where the paper leaves room: "n_overlap other clusters"
// counts distinct scans, so two pieces of one object in one later scan count once; supports may
// come from earlier or later scans, so an old cluster is confirmed when a new one lands on it.
// Fringe clusters: a cluster, from any scan, that itself overlaps a support cluster by Equation 4
// (its own volume and score) is a change too; it completes the object's outline. Fringe clusters
// do not confirm further fringes.
// Presence (ours, off by default): a disappearing cluster whose members earlier scans of the
// sortie mostly saw in place is contradicted by the sortie itself and is not mapped (see
// presence.hpp for why: a post at 8 to 19 m that one scan's lines miss, its edge voxels crossed
// under a few centimetres of pose error, was seen by other scans).
// Evidence (ours, off by default): with evidence_min > 0 a cluster with its n_overlap supports
// becomes a support cluster only when its own score plus, for each supporting scan, the best
// score among that scan's clusters that support it reaches evidence_min. A low operating point
// then lets doubtful clusters into the map, and an object is confirmed once enough of them agree
// (a small object seen in 4 scans at 0.3 to 0.5 each), while one confident cluster among doubtful
// neighbours is not confirmed by them alone.
//
// The state is a plain struct the caller keeps; update() takes one scan's clusters and returns
// the clusters confirmed by this scan, old or new, each once, so changes are reported while the
// sortie runs. Cost: each new cluster is tested against every stored one of its kind (a box test
// on contiguous memory), linear in the map's size per cluster.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"

namespace mapdiff::change_map {

enum class Kind : std::uint8_t { Appearing, Disappearing };

struct Box {
    Eigen::Vector3d min = Eigen::Vector3d::Zero();  // world frame, metres
    Eigen::Vector3d max = Eigen::Vector3d::Zero();
};

// One cluster of one scan, as the detector hands it over.
struct Observation {
    Box box;
    Kind kind = Kind::Appearing;
    double score = 0.0;  // classification score in [0, 1], higher: more likely a real change
    std::uint32_t point_count = 0;
    double seen_in_place = 0.0;  // disappearing: share of members earlier scans saw in place
};

struct Config {
    int n_overlap = 2;  // supports from this many other scans confirm a cluster
    // Every box grows by this on each side before volumes are taken. Half the 7.5 cm default
    // map voxel: a cluster of voxel centres then covers its voxels, and a flat cluster (one
    // layer of voxels, a wall seen edge-on) has a volume instead of 0.
    double box_padding_m = 0.0375;
    double min_score = 0.0;     // clusters scoring below this are not mapped at all
    bool fringe = true;         // also confirm clusters that overlap a support cluster
    double evidence_min = 0.0;  // own score + best support score per scan; 0: the paper's rule
    // Presence (ours): a disappearing cluster more than this share of whose members an earlier
    // scan of the sortie saw in place (methods/presence.hpp) is not mapped. 1: off (the paper).
    double max_seen_in_place = 1.0;
};

enum class Status : std::uint8_t {
    Candidate,  // not (yet) a change
    Support,    // seen by n_overlap other scans: a change
    Fringe      // overlaps a support cluster: a change
};

struct Cluster {
    Observation observation;
    Box padded;            // the box used for overlaps
    double volume = 0.0;   // of `padded`, cubic metres
    std::size_t scan = 0;  // which update() call brought it (0-based)
    std::size_t index_in_scan = 0;
    std::uint32_t supporting_scans = 0;  // distinct other scans that support it
    std::size_t last_support_scan = static_cast<std::size_t>(-1);
    double last_support_score = 0.0;  // the best support from last_support_scan so far
    double evidence = 0.0;            // own score + the best support score of each scan
    Status status = Status::Candidate;
};

struct ChangeMap {
    std::vector<Cluster> clusters;  // in arrival order; the index is the cluster's id
    std::size_t scans = 0;          // update() calls so far
};

struct Confirmation {
    std::size_t cluster = 0;  // index in ChangeMap::clusters
    std::size_t scan = 0;
    std::size_t index_in_scan = 0;  // position in that scan's observations
    Status status = Status::Support;
};

// "" when valid, else one line naming the parameter.
std::string validate(const Config& config);

// V(a ∩ b) / V(a); 0 when a has no volume.
double overlap_ratio(const Box& a, const Box& b);

// The box and point count of each cluster 0..cluster_count-1 of a clustering (labels -1 are
// skipped; non-finite points too), in the world frame: origin + point. Kind and score are left
// for the caller (the classifier gives the score). A label with no points gets an empty box.
std::vector<Observation> observations_from_labels(std::span<const Eigen::Vector3f> points,
                                                  std::span<const std::int32_t> labels,
                                                  std::int32_t cluster_count,
                                                  const Eigen::Vector3d& origin,
                                                  Kind kind);

// A detector's dynamic clusters (ChangeResult::clusters with dynamic set) as observations, their
// boxes moved to the world frame (origin + box); `taken` gets the index in `clusters` of each.
std::vector<Observation> observations_from_clusters(std::span<const mapdiff::Cluster> clusters,
                                                    const Eigen::Vector3d& origin,
                                                    std::vector<std::size_t>* taken = nullptr);

// Adds one scan's clusters (observations with a score below min_score, disappearing ones seen in
// place more than max_seen_in_place, a non-finite or inverted box are skipped but keep their index)
// and returns the clusters confirmed now, in cluster order.
std::vector<Confirmation> update(ChangeMap& map,
                                 std::span<const Observation> observations,
                                 const Config& config);

}  // namespace mapdiff::change_map
