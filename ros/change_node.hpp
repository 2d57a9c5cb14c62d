#pragma once
// What mapdiff_node does with each cloud, without ROS types so that it is tested without a ROS
// master: the reference (or a saved model) is loaded once, every scan goes through the same
// online pipeline as `mapdiff sequence` (OnlineDetector: ndt-class votes over the sequence;
// SequenceChangeMap: the accumulated change map; ChangeTracker: the clusters of a method that
// reports them (occupancy), mapped over the sortie and confirmed as they come; with `align`,
// SequenceAligner first, as `sequence --align`), and the outputs the node publishes come back as
// clouds in the reference's frame.

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mapdiff/align/sequence_aligner.hpp"
#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/methods/change_tracker.hpp"
#include "mapdiff/methods/detector.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::ros1 {

struct NodeConfig {
    std::string method = "c2c";
    Settings settings;           // the method's parameters, key=value
    std::string reference_path;  // a cloud file (world frame), or
    std::string model_path;      // a saved model (mapdiff detect --save-model)
    int threads = 0;             // 0: all cores
    // Align each scan to the reference from its pose first (icp, ndt, pf; "none": as given).
    std::string align = "none";
    Settings align_settings;  // AlignConfig's parameters, key=value
    align::SequenceAlignConfig align_sequence;
    // Change mapping of a method's clusters, as `sequence --n-overlap`, `--evidence` and
    // `--seen-in-place` (negative: the detector's default, mapping_defaults), and
    // `--retire-after` (0: never).
    int n_overlap = 2;
    double evidence = -1;
    double seen_in_place = -1;
    int retire_after_scans = 0;
};

struct NodeOutput {
    // The scan in the reference's frame with change (1 new), score and the method's fields.
    PointCloud appeared;
    // The reference points (or voxel centres) that are gone, with score; empty when the method
    // reports no reference side or nothing is gone.
    PointCloud disappeared;
    // The accumulated change map so far: for a method with clusters, the members of the confirmed
    // ones (ChangeTracker::cloud(), as `mapdiff sequence` writes), else SequenceChangeMap::cloud().
    PointCloud change_map;
    // The clusters this scan confirmed, one line each (ChangeTracker::describe).
    std::vector<std::string> confirmed;
    std::vector<Cluster> clusters;  // this scan's, boxes relative to the reference's origin
    std::size_t changed = 0, gone = 0;
    std::optional<align::ScanAlignment> alignment;  // with `align`: what it did to the pose
};

class ChangeNode {
  public:
    // Loads the reference or model and builds; errors name the file.
    static Expected<std::unique_ptr<ChangeNode>> create(const NodeConfig& config,
                                                        const RunContext& ctx);

    // One scan (in its own frame) with its pose (scan frame -> world; with `align`, where its
    // alignment starts).
    Expected<NodeOutput> process(const PointCloud& scan, const Eigen::Isometry3d& pose);

    const Eigen::Vector3d& origin() const { return origin_; }
    std::size_t scans() const { return scans_; }

  private:
    ChangeNode() = default;
    std::unique_ptr<Detector> detector_;
    std::optional<PointCloud> reference_;  // unset with a model file
    std::size_t reference_size_ = 0;
    Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
    std::unique_ptr<OnlineDetector> online_;
    std::unique_ptr<SequenceChangeMap> map_;
    std::unique_ptr<ChangeTracker> tracker_;
    bool tracks_ = false;  // some scan reported clusters
    std::optional<align::SequenceAligner> aligner_;
    RunContext ctx_;
    std::uint32_t scans_ = 0;
};

}  // namespace mapdiff::ros1
