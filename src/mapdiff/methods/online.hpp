#pragma once
// A method run online over a sequence of scans, as `mapdiff sequence`, `mapdiff bench` and the
// bindings' Sequence run it: the model is built once from the reference, then each scan
// (already in the reference's frame and origin) is judged in turn. ndt-class with `voting` runs
// its stages itself so that each scan votes into the sequence's grid before it is judged
// (ndt_class.hpp, stage 3); every other method is its detector's build and detect.

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <span>

#include "mapdiff/methods/detector.hpp"
#include "mapdiff/methods/ndt_class.hpp"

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
    // One scan, in the reference's frame and origin.
    Expected<ChangeResult> detect(const PointCloud& aligned, const RunContext& ctx);

  private:
    const Detector& detector_;
    bool voting_ = false;
    ndt_class::Config class_config_;
    std::shared_ptr<const Model> model_;
    std::optional<ndt_class::Model> class_model_;
    std::optional<ndt_class::VoteGrid> votes_;
};

}  // namespace mapdiff
