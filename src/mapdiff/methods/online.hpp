#pragma once
// A method run online over a sequence of scans, as `mapdiff sequence`, `mapdiff bench`,
// mapdiff_node and the bindings' Sequence run it: the model is built once from the reference,
// then each scan (already in the reference's frame and origin) is judged in turn. ndt-class with
// `voting` runs its stages itself so that each scan votes into the sequence's grid before it is
// judged (ndt_class.hpp, stage 3); every other method is its detector's build and detect.

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <span>
#include <vector>

#include "mapdiff/methods/detector.hpp"
#include "mapdiff/methods/ndt_class.hpp"
#include "mapdiff/methods/presence.hpp"

namespace mapdiff {

// A scan put into the reference's frame and origin by `scan_pose` (scan -> reference, world
// coordinates, double precision). A scan without a sensor pose was taken at its own frame's
// origin, so after the move its sensor sits at scan_pose (methods that cast rays need it).
PointCloud to_reference_frame(const PointCloud& scan,
                              const Eigen::Isometry3d& scan_pose,
                              const Eigen::Vector3d& reference_origin);

class OnlineDetector {
  public:
    explicit OnlineDetector(const Detector& detector);

    bool voting() const { return voting_; }
    const ndt_class::Config& class_config() const { return class_config_; }
    // The sequence's votes (voting only; null otherwise).
    const ndt_class::VoteGrid* votes() const { return votes_ ? &*votes_ : nullptr; }

    // Builds the model and starts a fresh sequence (empty vote grid). The error is the method's.
    Expected<void> build(const PointCloud& reference, const RunContext& ctx);
    // The same from the scans the reference was merged from, for methods that cast rays from
    // each (Detector::builds_from_scans); other methods build on `reference`.
    Expected<void> build(const PointCloud& reference,
                         std::span<const PointCloud> reference_scans,
                         const RunContext& ctx);
    // A model loaded from a file (Detector::load_model) in place of build(). Voting builds its
    // own ndt-class map and needs the reference itself.
    Expected<void> use(std::shared_ptr<const Model> model);
    // Presence (presence.hpp), off by default (it costs a lookup per scan point): with it on,
    // occupancy's disappearing clusters get their seen_in_place from the earlier scans since
    // build() or use().
    void track_presence(bool on) { track_presence_ = on; }
    // One scan, in the reference's frame and origin.
    Expected<ChangeResult> detect(const PointCloud& aligned, const RunContext& ctx);

  private:
    const Detector& detector_;
    bool voting_ = false;
    ndt_class::Config class_config_;
    PlatformCrop crop_;  // the detector's, for the voting path
    Platform reference_platform_;
    std::shared_ptr<const Model> model_;
    std::optional<ndt_class::Model> class_model_;
    std::optional<ndt_class::VoteGrid> votes_;
    bool track_presence_ = false;
    std::optional<double> presence_voxel_m_;  // occupancy's map resolution
    Presence presence_;
};

// The change map of a sequence: for ndt-class with voting, the votes its OnlineDetector holds;
// for every other method, the union of each scan's changed points in the reference's frame.
class SequenceChangeMap {
  public:
    SequenceChangeMap(const OnlineDetector& online, const Eigen::Vector3d& reference_origin)
        : online_(online), origin_(reference_origin) {}
    bool voting() const { return online_.voting(); }

    // One scan's result; `aligned` is the scan in the reference's frame and origin. Nothing to
    // do when voting (the detector voted already).
    void add(const PointCloud& aligned, const ChangeResult& result, std::uint32_t scan);
    // Voting: one entry per voxel with votes either way, fields votes_new, votes_gone, change
    // (1 where either reaches vote_threshold) and gone (1 where the gone votes do). Otherwise the
    // changed points with change (all 1), score and scan (the scan's index).
    PointCloud cloud() const { return voting() ? vote_cloud() : point_cloud(); }

  private:
    PointCloud point_cloud() const;
    PointCloud vote_cloud() const;
    const OnlineDetector& online_;
    Eigen::Vector3d origin_;
    std::vector<Eigen::Vector3f> points_;
    std::vector<float> scores_;
    std::vector<std::uint32_t> scan_ids_;
};

}  // namespace mapdiff
