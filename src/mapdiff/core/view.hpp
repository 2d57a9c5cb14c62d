#pragma once
// Where a sensor looked: the directions, from where it stood, in which it has returns. A point
// in a direction with no return within angle_deg lies outside what that sensor saw (outside its
// field of view, or where its beams came back with nothing), so a comparison with its cloud can
// say nothing about it: neither that it is new nor that it is gone. (The office's reference, a
// UTM-30LX sweep with a 90 deg blind sector, has no ray toward the tall shelf that a scan 19 cm
// away sees, seed 6: 413 flagged static points; docs/reproduction.md.)

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

namespace mapdiff {

class SampledDirections {
  public:
    SampledDirections() = default;
    // The rays from `sensor` to every finite point (a point at the sensor has none).
    SampledDirections(std::span<const Eigen::Vector3f> points,
                      const Eigen::Vector3f& sensor,
                      double angle_deg);

    // The same set from its unit rays (directions(), as a model file keeps them), bit for bit.
    static SampledDirections from_directions(std::span<const Eigen::Vector3f> units,
                                             const Eigen::Vector3f& sensor,
                                             double angle_deg);

    bool empty() const { return keyed_.empty(); }
    std::size_t size() const { return keyed_.size(); }
    const Eigen::Vector3f& sensor() const { return sensor_; }
    double angle_deg() const { return angle_deg_; }
    std::vector<Eigen::Vector3f> directions() const;  // the unit rays, in key order
    // Whether some ray lies within angle_deg of the one from the sensor to x (false for a
    // non-finite x or one at the sensor).
    bool sampled(const Eigen::Vector3f& x) const;

  private:
    SampledDirections(const Eigen::Vector3f& sensor, double angle_deg);
    void add(const Eigen::Vector3f& unit);
    void sort_keys();

    Eigen::Vector3f sensor_ = Eigen::Vector3f::Zero();
    double angle_deg_ = 0;
    float inv_cell_ = 0, cos_angle_ = 1;
    std::vector<std::pair<std::uint64_t, Eigen::Vector3f>> keyed_;  // by cell of the direction
};

// 1 on each point with test[i] set (an empty `test`: every point) that `seen` did not sample;
// 0 elsewhere.
std::vector<std::uint8_t> unsampled(const SampledDirections& seen,
                                    std::span<const Eigen::Vector3f> points,
                                    std::span<const std::uint8_t> test);

}  // namespace mapdiff
