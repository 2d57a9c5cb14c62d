#pragma once
// Scans and poses from a ROS 1 bag, for `mapdiff sequence --bag`. The interface holds no ROS
// type, so the CLI compiles without ROS headers; bag_reader.cpp uses rosbag.
//
// Stamps: a message's header.stamp, or the time the bag recorded it when that stamp is zero
// (publishers that leave it unset). Errors are one line starting with the bag's path.

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/io/trajectory_io.hpp"

namespace mapdiff::ros1 {

// The sensor_msgs/PointCloud2 messages of one topic, in bag time order, read one at a time.
class BagClouds {
  public:
    // Fails on a file that is not a readable bag, a topic with no messages (the error lists the
    // bag's topics) or of another type.
    static Expected<BagClouds> open(const std::filesystem::path& bag, const std::string& topic);
    BagClouds(BagClouds&&) noexcept;
    BagClouds& operator=(BagClouds&&) noexcept;
    ~BagClouds();

    std::size_t size() const { return stamps_.size(); }
    const std::vector<double>& stamps() const { return stamps_; }  // seconds
    const std::vector<std::string>& frames() const { return frames_; }
    // Message i as a cloud (cloud_msg.hpp); errors name "BAG TOPIC #i".
    Expected<PointCloud> cloud(std::size_t i) const;

  private:
    struct Impl;
    explicit BagClouds(std::unique_ptr<Impl> impl);
    std::unique_ptr<Impl> impl_;
    std::vector<double> stamps_;
    std::vector<std::string> frames_;
};

// Every pose on `topic`: geometry_msgs/PoseStamped, PoseWithCovarianceStamped, TransformStamped
// or nav_msgs/Odometry, each taken as the scan frame -> world transform at its stamp.
Expected<std::vector<io::StampedPose>> read_bag_poses(const std::filesystem::path& bag,
                                                      const std::string& topic);

}  // namespace mapdiff::ros1
