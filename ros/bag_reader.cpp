#include "bag_reader.hpp"

#include <rosbag/bag.h>
#include <rosbag/view.h>

#include <cmath>
#include <map>

#include "cloud_msg.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/pose_io.hpp"
#include "ros_msgs.hpp"

namespace mapdiff::ros1 {

namespace {

std::string cat_path(const std::filesystem::path& bag, const std::string& rest) {
    std::string s = bag.string();
    return s.append(": ").append(rest);
}

Expected<std::unique_ptr<rosbag::Bag>> open_bag(const std::filesystem::path& path) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec))
        return make_error(cat_path(path, "no such file"));
    auto bag = std::make_unique<rosbag::Bag>();
    try {
        bag->open(path.string(), rosbag::bagmode::Read);
    } catch (const std::exception& e) {
        return make_error(
            cat_path(path, std::string("not a readable ROS bag (").append(e.what()).append(")")));
    }
    return bag;
}

// "/a (type), /b (type)": what a user can choose from when a topic is missing.
std::string topic_list(const rosbag::Bag& bag) {
    rosbag::View all(bag);
    std::map<std::string, std::string> topics;
    for (const rosbag::ConnectionInfo* c : all.getConnections()) topics[c->topic] = c->datatype;
    if (topics.empty()) return "the bag has no messages";
    std::string s = "the bag has ";
    bool first = true;
    for (const auto& [topic, type] : topics) {
        s.append(first ? "" : ", ").append(topic).append(" (").append(type).append(")");
        first = false;
    }
    return s;
}

// The topic's one datatype, or an error naming what the bag holds.
Expected<std::string> topic_type(const rosbag::Bag& bag,
                                 const std::filesystem::path& path,
                                 const std::string& topic) {
    rosbag::View view(bag, rosbag::TopicQuery(topic));
    if (view.size() == 0)
        return make_error(cat_path(path, "no messages on topic " + topic + "; " + topic_list(bag)));
    std::string type;
    for (const rosbag::ConnectionInfo* c : view.getConnections()) {
        if (!type.empty() && c->datatype != type)
            return make_error(
                cat_path(path, "topic " + topic + " mixes " + type + " and " + c->datatype));
        type = c->datatype;
    }
    return type;
}

double stamp_of(const ros::Time& header, const ros::Time& recorded) {
    return header.isZero() ? recorded.toSec() : header.toSec();
}

template <class Quaternion>
Expected<Eigen::Isometry3d> pose_of(double x, double y, double z, const Quaternion& q) {
    // The same check and construction as a TUM line (io/trajectory_io.cpp), so a pose topic
    // written from a TUM file gives the same poses bit for bit.
    if (!std::isfinite(x + y + z + q.x + q.y + q.z + q.w))
        return make_error("pose holds a non-finite number");
    return io::pose_from_unit_quaternion(x, y, z, q.x, q.y, q.z, q.w);
}

// One message of a supported pose type as (stamp, pose).
Expected<io::StampedPose> pose_message(const rosbag::MessageInstance& m) {
    const ros::Time t = m.getTime();
    Expected<Eigen::Isometry3d> pose = make_error("unsupported");
    double stamp = 0;
    if (auto p = m.instantiate<PoseStamped>()) {
        const auto& o = p->pose;
        pose = pose_of(o.position.x, o.position.y, o.position.z, o.orientation);
        stamp = stamp_of(p->header.stamp, t);
    } else if (auto c = m.instantiate<PoseWithCovarianceStamped>()) {
        const auto& o = c->pose.pose;
        pose = pose_of(o.position.x, o.position.y, o.position.z, o.orientation);
        stamp = stamp_of(c->header.stamp, t);
    } else if (auto f = m.instantiate<TransformStamped>()) {
        const auto& o = f->transform;
        pose = pose_of(o.translation.x, o.translation.y, o.translation.z, o.rotation);
        stamp = stamp_of(f->header.stamp, t);
    } else if (auto d = m.instantiate<Odometry>()) {
        const auto& o = d->pose.pose;
        pose = pose_of(o.position.x, o.position.y, o.position.z, o.orientation);
        stamp = stamp_of(d->header.stamp, t);
    }
    if (!pose) return pose.error();
    return io::StampedPose{stamp, *pose};
}

bool is_pose_type(const std::string& type) {
    return type == "geometry_msgs/PoseStamped" ||
           type == "geometry_msgs/PoseWithCovarianceStamped" ||
           type == "geometry_msgs/TransformStamped" || type == "nav_msgs/Odometry";
}

}  // namespace

struct BagClouds::Impl {
    std::filesystem::path path;
    std::string topic;
    std::unique_ptr<rosbag::Bag> bag;
    std::unique_ptr<rosbag::View> view;
    std::vector<rosbag::MessageInstance> messages;  // point into *bag
};

BagClouds::BagClouds(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
BagClouds::BagClouds(BagClouds&&) noexcept = default;
BagClouds& BagClouds::operator=(BagClouds&&) noexcept = default;
BagClouds::~BagClouds() = default;

Expected<BagClouds> BagClouds::open(const std::filesystem::path& path, const std::string& topic) {
    auto bag = open_bag(path);
    if (!bag) return bag.error();
    auto impl = std::make_unique<Impl>();
    impl->path = path;
    impl->topic = topic;
    impl->bag = std::move(bag).value();
    try {
        auto type = topic_type(*impl->bag, path, topic);
        if (!type) return type.error();
        if (*type != "sensor_msgs/PointCloud2")
            return make_error(cat_path(
                path, "topic " + topic + " holds " + *type + ", not sensor_msgs/PointCloud2"));
        impl->view = std::make_unique<rosbag::View>(*impl->bag, rosbag::TopicQuery(topic));
        std::vector<double> stamps;
        std::vector<std::string> frames;
        // Stamps and frames need the headers, so each message is read here once; the points
        // are converted only when asked for.
        for (const rosbag::MessageInstance& m : *impl->view) {
            auto msg = m.instantiate<PointCloud2>();
            if (!msg)
                return make_error(
                    cat_path(path, "a message on " + topic + " is not a PointCloud2"));
            stamps.push_back(stamp_of(msg->header.stamp, m.getTime()));
            frames.push_back(to_std(msg->header.frame_id));
            impl->messages.push_back(m);
        }
        BagClouds clouds(std::move(impl));
        clouds.stamps_ = std::move(stamps);
        clouds.frames_ = std::move(frames);
        return clouds;
    } catch (const std::exception& e) {
        return make_error(cat_path(
            path, std::string("cannot read topic ").append(topic).append(": ").append(e.what())));
    }
}

Expected<PointCloud> BagClouds::cloud(std::size_t i) const {
    std::string name = impl_->path.string();
    name.append(" ").append(impl_->topic).append(" #").append(std::to_string(i));
    if (i >= impl_->messages.size()) return make_error(name + ": no such message");
    try {
        auto msg = impl_->messages[i].instantiate<PointCloud2>();
        if (!msg) return make_error(name + ": not a PointCloud2");
        return from_msg(*msg, name);
    } catch (const std::exception& e) {
        return make_error(name + ": cannot read: " + e.what());
    }
}

Expected<std::vector<io::StampedPose>> read_bag_poses(const std::filesystem::path& path,
                                                      const std::string& topic) {
    auto bag = open_bag(path);
    if (!bag) return bag.error();
    try {
        auto type = topic_type(**bag, path, topic);
        if (!type) return type.error();
        if (!is_pose_type(*type))
            return make_error(cat_path(path, "topic " + topic + " holds " + *type +
                                                 ", not a pose (geometry_msgs/PoseStamped, "
                                                 "PoseWithCovarianceStamped, TransformStamped or "
                                                 "nav_msgs/Odometry)"));
        std::vector<io::StampedPose> poses;
        rosbag::View view(**bag, rosbag::TopicQuery(topic));
        for (const rosbag::MessageInstance& m : view) {
            auto pose = pose_message(m);
            if (!pose)
                return make_error(cat_path(path, topic + " message " +
                                                     std::to_string(poses.size()) + ": " +
                                                     pose.error().message));
            poses.push_back(*pose);
        }
        return poses;
    } catch (const std::exception& e) {
        return make_error(cat_path(
            path, std::string("cannot read topic ").append(topic).append(": ").append(e.what())));
    }
}

}  // namespace mapdiff::ros1
