// mapdiff_node: change detection on a live PointCloud2 stream against a reference map.
//
// Subscribes  points     (sensor_msgs/PointCloud2), and with ~pose_topic a pose topic
//                        (geometry_msgs/PoseStamped or nav_msgs/Odometry, ~pose_type).
// Publishes   ~appeared     PointCloud2: the scan in ~map_frame with change (uint8) and score
//             ~disappeared  PointCloud2: reference points (or voxel centres) gone, with score
//             ~change_map   PointCloud2 (latched): the change map accumulated over the sortie
//             ~clusters     visualization_msgs/MarkerArray: this scan's cluster boxes
// Parameters  ~method (c2c), ~reference or ~model (file), the method's parameters by name
//             (~threshold_m), ~parameters (dict key: value), ~set (list of "key=value"),
//             ~threads (0 = all), ~map_frame (map),
//             ~pose_topic ("": clouds already in the reference frame), ~pose_type (pose |
//             odometry), ~pose_tolerance (0.05 s), ~align (none | icp | ndt | pf: align each
//             cloud to the reference from its pose first, as `mapdiff sequence --align`),
//             ~align_set (list of "key=value"), ~allow_degenerate, ~align_chain (false),
//             ~n_overlap (2), ~evidence and ~seen_in_place (-1: the forest's saved ones, else
//             0 and 1): change mapping of a method's clusters (occupancy), as `mapdiff
//             sequence --n-overlap --evidence --seen-in-place`; ~retire_after_scans (0:
//             never) as `--retire-after`;
//             each confirmed change is logged at once (ROS_INFO) and ~change_map then holds
//             the confirmed clusters' members.
// The work per cloud is ChangeNode::process (change_node.hpp), shared with the tests; the
// PointCloud2 conversion is cloud_msg.hpp, shared with `mapdiff sequence --bag`.

#include <ros/ros.h>

#include <algorithm>
#include <deque>
#include <sstream>

#include "change_node.hpp"
#include "cloud_msg.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/trajectory_lookup.hpp"
#include "mapdiff/methods/registry.hpp"
#include "ros_msgs.hpp"

namespace {

using mapdiff::ros1::ChangeNode;
using mapdiff::ros1::Header;
using mapdiff::ros1::Marker;
using mapdiff::ros1::MarkerArray;
using mapdiff::ros1::NodeConfig;
using mapdiff::ros1::Odometry;
using mapdiff::ros1::PointCloud2;
using mapdiff::ros1::PoseStamped;

std::string xmlrpc_text(XmlRpc::XmlRpcValue& v) {
    switch (v.getType()) {
        case XmlRpc::XmlRpcValue::TypeString:
            return static_cast<std::string>(v);
        case XmlRpc::XmlRpcValue::TypeBoolean:
            return static_cast<bool>(v) ? "true" : "false";
        case XmlRpc::XmlRpcValue::TypeInt:
            return std::to_string(static_cast<int>(v));
        case XmlRpc::XmlRpcValue::TypeDouble: {
            std::ostringstream s;
            s.precision(17);
            s << static_cast<double>(v);
            return s.str();
        }
        default:
            return {};
    }
}

// The method's own parameter names as private params (~threshold_m), then ~parameters (a dict),
// then ~set (a list of "key=value", or one string of them separated by spaces): later wins.
bool read_settings(ros::NodeHandle& pnh, const std::string& method, mapdiff::Settings& out) {
    if (const mapdiff::MethodEntry* entry = mapdiff::find_method(method))
        for (const mapdiff::ParamInfo& p : entry->defaults) {
            XmlRpc::XmlRpcValue v;
            if (pnh.getParam(p.key, v)) out.emplace_back(p.key, xmlrpc_text(v));
        }
    XmlRpc::XmlRpcValue params;
    if (pnh.getParam("parameters", params) && params.getType() == XmlRpc::XmlRpcValue::TypeStruct)
        for (auto& [key, value] : params) out.emplace_back(key, xmlrpc_text(value));
    XmlRpc::XmlRpcValue set;
    if (pnh.getParam("set", set)) {
        std::vector<std::string> items;
        if (set.getType() == XmlRpc::XmlRpcValue::TypeArray) {
            for (int i = 0; i < set.size(); ++i) items.push_back(xmlrpc_text(set[i]));
        } else {
            std::istringstream words(xmlrpc_text(set));
            for (std::string w; words >> w;) items.push_back(w);
        }
        for (const std::string& s : items) {
            const auto eq = s.find('=');
            if (eq == std::string::npos || eq == 0) {
                ROS_FATAL("~set '%s': expected key=value", s.c_str());
                return false;
            }
            out.emplace_back(s.substr(0, eq), s.substr(eq + 1));
        }
    }
    return true;
}

mapdiff::ros1::Point point_of(const Eigen::Vector3d& v) {
    mapdiff::ros1::Point p;
    p.x = v.x();
    p.y = v.y();
    p.z = v.z();
    return p;
}

MarkerArray cluster_markers(const std::vector<mapdiff::Cluster>& clusters,
                            const Eigen::Vector3d& origin,
                            const Header& header) {
    MarkerArray markers;
    Marker clear;
    clear.header = header;
    clear.action = Marker::DELETEALL;
    markers.markers.push_back(clear);
    for (const mapdiff::Cluster& c : clusters) {
        Marker m;
        m.header = header;
        m.ns = c.appeared ? "appeared" : "disappeared";
        m.id = static_cast<int>(c.id);
        m.type = Marker::CUBE;
        m.action = Marker::ADD;
        const Eigen::Vector3d lo = origin + c.box_min.cast<double>();
        const Eigen::Vector3d hi = origin + c.box_max.cast<double>();
        m.pose.position = point_of((lo + hi) / 2);
        m.pose.orientation.w = 1;
        m.scale.x = std::max(hi.x() - lo.x(), 0.01);
        m.scale.y = std::max(hi.y() - lo.y(), 0.01);
        m.scale.z = std::max(hi.z() - lo.z(), 0.01);
        m.color.r = c.appeared ? 0.1f : 0.9f;
        m.color.g = c.appeared ? 0.8f : 0.1f;
        m.color.b = 0.1f;
        m.color.a = 0.5f;
        markers.markers.push_back(m);
    }
    return markers;
}

class Node {
  public:
    Node(ros::NodeHandle& nh, ros::NodeHandle& pnh, std::unique_ptr<ChangeNode> core)
        : core_(std::move(core)) {
        pnh.param<std::string>("map_frame", map_frame_, "map");
        pnh.param<std::string>("pose_topic", pose_topic_, "");
        pnh.param<double>("pose_tolerance", lookup_.tolerance_s, 0.05);
        std::string pose_type;
        pnh.param<std::string>("pose_type", pose_type, "pose");
        appeared_ = pnh.advertise<PointCloud2>("appeared", 2);
        disappeared_ = pnh.advertise<PointCloud2>("disappeared", 2);
        change_map_ = pnh.advertise<PointCloud2>("change_map", 1, true);
        clusters_ = pnh.advertise<MarkerArray>("clusters", 2);
        if (!pose_topic_.empty()) {
            if (pose_type == "odometry")
                pose_sub_ = nh.subscribe(pose_topic_, 200, &Node::on_odometry, this);
            else
                pose_sub_ = nh.subscribe(pose_topic_, 200, &Node::on_pose, this);
        }
        cloud_sub_ = nh.subscribe("points", 5, &Node::on_cloud, this);
    }

  private:
    void add_pose(const Header& h, const mapdiff::ros1::Pose& p) {
        const auto& q = p.orientation;
        poses_.push_back(
            {h.stamp.toSec(), mapdiff::pose_from_xyz_quat(p.position.x, p.position.y, p.position.z,
                                                          q.x, q.y, q.z, q.w)});
        if (poses_.size() > 2000) poses_.pop_front();  // a few minutes at odometry rates
    }
    void on_pose(const PoseStamped::ConstPtr& m) { add_pose(m->header, m->pose); }
    void on_odometry(const Odometry::ConstPtr& m) { add_pose(m->header, m->pose.pose); }

    void on_cloud(const PointCloud2::ConstPtr& msg) {
        Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
        Header out = msg->header;
        if (!pose_topic_.empty()) {
            const std::vector<mapdiff::io::StampedPose> sorted =
                mapdiff::io::sorted_by_time({poses_.begin(), poses_.end()});
            auto found = mapdiff::io::pose_at_time(sorted, msg->header.stamp.toSec(), lookup_);
            if (!found) {
                ROS_WARN_THROTTLE(5, "cloud at %.3f s skipped: %s", msg->header.stamp.toSec(),
                                  found.error().message.c_str());
                return;
            }
            pose = *found;
            out.frame_id = mapdiff::ros1::to_msg_string(map_frame_);
        }
        auto cloud = mapdiff::ros1::from_msg(*msg, "cloud");
        if (!cloud) {
            ROS_WARN_THROTTLE(5, "%s", cloud.error().message.c_str());
            return;
        }
        auto result = core_->process(*cloud, pose);
        if (!result) {
            ROS_WARN_THROTTLE(5, "cloud skipped: %s", result.error().message.c_str());
            return;
        }
        if (result->alignment && !result->alignment->used)
            ROS_WARN("cloud at %.3f s: align: %s; detected in the given pose",
                     msg->header.stamp.toSec(), result->alignment->fallback.c_str());
        publish(appeared_, result->appeared, out);
        publish(disappeared_, result->disappeared, out);
        publish(change_map_, result->change_map, out);
        clusters_.publish(cluster_markers(result->clusters, core_->origin(), out));
        for (const std::string& line : result->confirmed) ROS_INFO("%s", line.c_str());
        ROS_DEBUG("scan %zu: %zu new, %zu gone", core_->scans(), result->changed, result->gone);
    }

    static void publish(ros::Publisher& pub,
                        const mapdiff::PointCloud& cloud,
                        const Header& header) {
        auto msg = mapdiff::ros1::to_msg(cloud);
        if (!msg) {
            ROS_WARN_THROTTLE(5, "cannot publish: %s", msg.error().message.c_str());
            return;
        }
        msg->header = header;
        pub.publish(*msg);
    }

    std::unique_ptr<ChangeNode> core_;
    std::string map_frame_, pose_topic_;
    mapdiff::io::PoseLookupConfig lookup_;
    std::deque<mapdiff::io::StampedPose> poses_;
    ros::Publisher appeared_, disappeared_, change_map_, clusters_;
    ros::Subscriber cloud_sub_, pose_sub_;
};

}  // namespace

int main(int argc, char** argv) {
    ros::init(argc, argv, "mapdiff_node");
    ros::NodeHandle nh, pnh("~");
    NodeConfig config;
    pnh.param<std::string>("method", config.method, "c2c");
    pnh.param<std::string>("reference", config.reference_path, "");
    pnh.param<std::string>("model", config.model_path, "");
    pnh.param<int>("threads", config.threads, 0);
    if (!read_settings(pnh, config.method, config.settings)) return 1;
    pnh.param<std::string>("align", config.align, "none");
    pnh.param<bool>("allow_degenerate", config.align_sequence.allow_degenerate, false);
    pnh.param<bool>("align_chain", config.align_sequence.chain, false);
    pnh.param<int>("n_overlap", config.n_overlap, 2);
    pnh.param<double>("evidence", config.evidence, -1.0);
    pnh.param<double>("seen_in_place", config.seen_in_place, -1.0);
    pnh.param<int>("retire_after_scans", config.retire_after_scans, 0);
    std::vector<std::string> align_set;
    pnh.param<std::vector<std::string>>("align_set", align_set, {});
    for (const std::string& s : align_set) {
        const auto eq = s.find('=');
        if (eq == std::string::npos || eq == 0) {
            ROS_FATAL("~align_set '%s': expected key=value", s.c_str());
            return 1;
        }
        config.align_settings.emplace_back(s.substr(0, eq), s.substr(eq + 1));
    }
    mapdiff::RunContext ctx;
    ctx.log = [](std::string_view line) {
        ROS_INFO("%.*s", static_cast<int>(line.size()), line.data());
    };
    auto core = ChangeNode::create(config, ctx);
    if (!core) {
        ROS_FATAL("%s", core.error().message.c_str());
        return 1;
    }
    Node node(nh, pnh, std::move(core).value());
    ROS_INFO("mapdiff_node: %s ready", config.method.c_str());
    ros::spin();
    return 0;
}
