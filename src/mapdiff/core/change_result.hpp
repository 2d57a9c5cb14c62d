#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

// A group of change candidates a method judged together (occupancy: an HDBSCAN cluster).
struct Cluster {
    std::uint32_t id = 0;
    bool appeared = true;  // false: disappeared (points of the reference)
    // Axis-aligned box of the members, in the frame and origin of the points they index.
    Eigen::Vector3f box_min = Eigen::Vector3f::Zero();
    Eigen::Vector3f box_max = Eigen::Vector3f::Zero();
    std::uint32_t num_points = 0;
    float score = 0.0f;    // classification score in [0, 1], higher: more likely a real change
    bool dynamic = false;  // the classifier's verdict; static clusters' members are not changes
    // Indices of the members: into the scan points (appeared) or the reference entries.
    std::vector<std::uint32_t> members;
    std::vector<float> features;  // the classifier's inputs (occupancy_features.hpp); may be empty
    // Disappearing clusters in a sequence (OnlineDetector, methods/presence.hpp): the share of
    // the members an earlier scan of the sequence saw in place. 0 for a single detect.
    float seen_in_place = 0.0f;
};

// Points a result shares with the model that made it instead of holding a copy (occupancy's
// occupied voxel centres: 640k points, 7.7 MB, on bench_occupancy's goal case, copied on every
// detect before). Read-only; reads like a std::vector (a contiguous range, so it converts to a
// std::span), and the model's points stay alive while a result holds them.
class SharedPoints {
  public:
    SharedPoints() = default;
    explicit SharedPoints(std::shared_ptr<const std::vector<Eigen::Vector3f>> points)
        : points_(std::move(points)) {}
    // A result's own points (a copy).
    SharedPoints& operator=(std::vector<Eigen::Vector3f> points) {
        points_ = std::make_shared<const std::vector<Eigen::Vector3f>>(std::move(points));
        return *this;
    }
    const std::vector<Eigen::Vector3f>& vector() const { return points_ ? *points_ : none(); }
    operator const std::vector<Eigen::Vector3f>&() const { return vector(); }
    bool empty() const { return vector().empty(); }
    std::size_t size() const { return vector().size(); }
    const Eigen::Vector3f* data() const { return vector().data(); }
    const Eigen::Vector3f* begin() const { return data(); }
    const Eigen::Vector3f* end() const { return data() + size(); }
    const Eigen::Vector3f& operator[](std::size_t i) const { return vector()[i]; }

  private:
    static const std::vector<Eigen::Vector3f>& none() {
        static const std::vector<Eigen::Vector3f> empty;
        return empty;
    }
    std::shared_ptr<const std::vector<Eigen::Vector3f>> points_;
};

struct StageTime {
    std::string stage;
    double ms = 0.0;
};

// What a detector found. Both directions, each honest about what the scan observed:
//  scan side:      one entry per input scan point, in input order (or per output point, when
//                  the method reports at other points such as m3c2's core points);
//  reference side: one entry per reference point, or per occupied reference voxel when the method
//                  works on voxels (then reference_points holds their centres).
struct ChangeResult {
    std::vector<std::uint8_t> scan_change;  // 1: new in the scan
    std::vector<float> scan_score;          // higher: more likely changed; NaN for NaN points

    std::vector<std::uint8_t> reference_change;    // 1: gone from the reference
    std::vector<float> reference_score;            // higher: more likely gone
    std::vector<std::uint8_t> reference_observed;  // 1: the scan saw that place, so it can say
    SharedPoints reference_points;                 // empty: entries are the reference's points

    std::vector<Field> scan_fields;  // extra per-scan-point outputs of a method (e.g. distances)
    // The points the scan-side arrays describe when they are not the scan itself (e.g. m3c2's
    // voxel or given core points), in the reference frame and origin; unset: the scan's points.
    std::optional<PointCloud> output_points;
    std::vector<Cluster> clusters;
    std::vector<StageTime> timings;
    // Values a method derived from the data rather than took from its config (e.g. m3c2's
    // radii when set to 0), reported beside the parameters.
    std::vector<std::pair<std::string, double>> derived;

    std::size_t scan_changed_count() const;
    std::size_t reference_changed_count() const;
};

}  // namespace mapdiff
