#pragma once
// The ROS 1 message types mapdiff uses, instantiated with an allocator that C++20 accepts.
//
// Why: genmsg's C++ messages name `ContainerAllocator::template rebind<T>::other`, and the
// typedefs everyone uses (sensor_msgs::PointCloud2 = PointCloud2_<std::allocator<void>>) fail to
// compile in C++20, which removed std::allocator<void>::rebind. The message templates take any
// allocator; this one is std::allocator with rebind put back. The serialized form, MD5 sum and
// datatype do not depend on the allocator, so these messages are the standard ones on the wire
// and in bags (rosbag, rostopic and rviz see sensor_msgs/PointCloud2). Strings inside them are
// std::basic_string with this allocator: copy to and from std::string explicitly.

#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/PoseWithCovarianceStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <nav_msgs/Odometry.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_msgs/Header.h>
#include <visualization_msgs/MarkerArray.h>

#include <memory>
#include <string>

namespace mapdiff::ros1 {

template <class T>
struct Allocator : std::allocator<T> {
    Allocator() = default;
    template <class U>
    Allocator(const Allocator<U>&) noexcept {}
    template <class U>
    struct rebind {
        using other = Allocator<U>;
    };
};

using MsgString = std::basic_string<char, std::char_traits<char>, Allocator<char>>;

using Header = std_msgs::Header_<Allocator<void>>;
using Point = geometry_msgs::Point_<Allocator<void>>;
using Pose = geometry_msgs::Pose_<Allocator<void>>;
using PointField = sensor_msgs::PointField_<Allocator<void>>;
using PointCloud2 = sensor_msgs::PointCloud2_<Allocator<void>>;
using PoseStamped = geometry_msgs::PoseStamped_<Allocator<void>>;
using PoseWithCovarianceStamped = geometry_msgs::PoseWithCovarianceStamped_<Allocator<void>>;
using TransformStamped = geometry_msgs::TransformStamped_<Allocator<void>>;
using Odometry = nav_msgs::Odometry_<Allocator<void>>;
using Marker = visualization_msgs::Marker_<Allocator<void>>;
using MarkerArray = visualization_msgs::MarkerArray_<Allocator<void>>;

inline std::string to_std(const MsgString& s) {
    return {s.data(), s.size()};
}
inline MsgString to_msg_string(const std::string& s) {
    return {s.data(), s.size()};
}

}  // namespace mapdiff::ros1
