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
// Retiring (ours, off by default): with retire_after_scans W > 0, a cluster not yet a change
// that no cluster of its kind has overlapped for more than W scans (since its own scan or the
// last one that did) is retired: it is no longer compared, can no longer be confirmed or support
// another, and ChangeTracker drops its members. For a robot that runs for hours: without it
// every doubtful cluster of the sortie is kept, compared and its points held, in case a much
// later scan sees the same place again.
//
// The state is a plain struct the caller keeps; update() takes one scan's clusters and returns
// the clusters confirmed by this scan, old or new, each once, so changes are reported while the
// sortie runs. Cost: a hash grid over the boxes (box_grid.hpp) gives each new cluster the
// clusters of its kind whose cells meet its own, so a scan costs what its clusters overlap, not
// the size of the map; the results are those of testing every stored cluster (the test keeps
// that linear scan as its oracle). Give update() the same Config on every call of a sortie.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/methods/box_grid.hpp"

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
    // Retiring (ours): a candidate no cluster of its kind overlapped for more than this many
    // scans is retired. 0: never (the paper; the default, see README "Change mapping").
    int retire_after_scans = 0;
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
    std::size_t last_seen_scan = 0;  // its own scan, or the last that overlapped it (retiring)
    bool retired = false;
};

struct ChangeMap {
    std::vector<Cluster> clusters;         // in arrival order; the index is the cluster's id
    std::size_t scans = 0;                 // update() calls so far
    std::vector<std::size_t> retired_now;  // the clusters the last update() retired
    // What update() keeps to find clusters fast: the boxes by kind, the confirmation rule of
    // the last call (when it changes, every cluster is checked again), and with retiring the
    // candidates not yet retired and how many retired clusters the grids still list.
    BoxGrid grid[2];
    std::uint32_t last_required = 0;
    double last_evidence_min = -1.0;
    std::vector<std::uint32_t> open;
    std::size_t retired_in_grid = 0;
    std::size_t retired_total = 0;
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
// and returns the clusters confirmed now, in cluster order. With retiring, the candidates it
// retired first are in map.retired_now.
std::vector<Confirmation> update(ChangeMap& map,
                                 std::span<const Observation> observations,
                                 const Config& config);

}  // namespace mapdiff::change_map
