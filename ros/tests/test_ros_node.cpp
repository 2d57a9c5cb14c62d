// mapdiff_node's work per cloud (ChangeNode, ROS-free) against the library's one-shot
// detect_change on the same reference and scan, the change map it accumulates, and its errors;
// then the node itself: a roscore on a private port, mapdiff_node started on it, a pose and one
// cloud in the sensor frame published, the appeared points received in the map frame (skipped
// when roscore is not installed).

#include <gtest/gtest.h>
#include <ros/ros.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <thread>

#include "change_node.hpp"
#include "cli_test_util.hpp"
#include "cloud_msg.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/trajectory_io.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/registry.hpp"
#include "plate_sortie_test_util.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;
using mapdiff::ros1::ChangeNode;
using mapdiff::ros1::NodeConfig;

namespace {

// A 3 m x 3 m floor every 2 cm with an optional 0.4 m box top at (x0, 1.3).
PointCloud floor_with(bool box, float x0 = 1.3f) {
    PointCloud c;
    for (int i = 0; i < 150; ++i)
        for (int j = 0; j < 150; ++j) c.points.emplace_back(0.02f * i, 0.02f * j, 0.0f);
    if (box)
        for (int i = 0; i < 20; ++i)
            for (int j = 0; j < 20; ++j)
                c.points.emplace_back(x0 + 0.02f * i, 1.3f + 0.02f * j, 0.4f);
    c.width = static_cast<std::uint32_t>(c.points.size());
    return c;
}

std::size_t count_flags(const PointCloud& c) {
    const Field* f = c.field("change");
    if (!f) return 0;
    std::size_t n = 0;
    for (std::uint8_t v : f->as<std::uint8_t>()) n += v;
    return n;
}

class NodeLogic : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = test::fresh_test_dir("mapdiff_ros_node_");
        // The reference has a box at x = 0.3 that the scans lack; the scans have one at 1.3.
        ASSERT_TRUE(io::write_cloud(dir_ / "ref.ply", floor_with(true, 0.3f)).ok());
    }
    void TearDown() override { fs::remove_all(dir_); }
    fs::path dir_;
};

}  // namespace

TEST_F(NodeLogic, EachCloudMatchesOneShotDetectionAndTheMapAccumulates) {
    NodeConfig config;
    config.method = "c2c";
    config.settings = {{"threshold_m", "0.1"}};
    config.reference_path = (dir_ / "ref.ply").string();
    auto node = ChangeNode::create(config, {});
    ASSERT_TRUE(node.ok()) << node.error().message;

    auto detector = make_detector("c2c", config.settings);
    ASSERT_TRUE(detector.ok());
    const PointCloud reference = floor_with(true, 0.3f);
    // Scan k is stored 1 m * k along x from the reference frame; its pose adds that back.
    std::size_t total = 0;
    for (int k = 0; k < 2; ++k) {
        PointCloud scan = floor_with(true);
        for (auto& p : scan.points) p.x() -= 1.0f * k;
        const Eigen::Isometry3d pose(Eigen::Translation3d(1.0 * k, 0, 0));
        auto out = (*node)->process(scan, pose);
        ASSERT_TRUE(out.ok()) << out.error().message;
        auto oracle = detect_change(**detector, reference, scan, pose, {});
        ASSERT_TRUE(oracle.ok()) << oracle.error().message;
        ASSERT_EQ(out->appeared.size(), scan.size());
        EXPECT_EQ(out->appeared.field("change")->as<std::uint8_t>().size(), scan.size());
        const auto flags = out->appeared.field("change")->as<std::uint8_t>();
        EXPECT_TRUE(std::equal(flags.begin(), flags.end(), oracle->scan_change.begin()));
        EXPECT_EQ(out->changed, oracle->scan_changed_count());
        EXPECT_EQ(out->changed, 400u);  // the box top, in the reference frame
        // Appeared points come back in the reference frame.
        EXPECT_NEAR(out->appeared.points.back().x(), 1.3f + 0.38f, 1e-5);
        const PointCloud gone = annotate_reference(reference, *oracle);
        EXPECT_EQ(out->disappeared.size(), count_flags(gone));
        EXPECT_EQ(out->disappeared.size(), 400u);  // the reference's box top
        total += out->changed;
        EXPECT_EQ(out->change_map.size(), total);  // c2c's map: the union of changed points
    }
    EXPECT_EQ((*node)->scans(), 2u);
}

TEST_F(NodeLogic, BadConfigurationAndScansAreErrors) {
    NodeConfig config;
    config.reference_path = (dir_ / "missing.ply").string();
    auto missing = ChangeNode::create(config, {});
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("missing.ply"), std::string::npos);
    config.reference_path.clear();
    EXPECT_FALSE(ChangeNode::create(config, {}).ok());  // neither reference nor model
    config.reference_path = (dir_ / "ref.ply").string();
    config.method = "nope";
    EXPECT_FALSE(ChangeNode::create(config, {}).ok());
    config.method = "c2c";
    auto node = ChangeNode::create(config, {});
    ASSERT_TRUE(node.ok());
    EXPECT_FALSE((*node)->process(PointCloud{}, Eigen::Isometry3d::Identity()).ok());
}

// A 3 m x 3 m floor every 2 cm and a 0.4 m cube's top and two sides at (1.5, 1.5), as the
// sequence tests' scans.
PointCloud floor_and_cube() {
    PointCloud c = floor_with(false);
    for (int i = 0; i < 20; ++i)
        for (int j = 0; j < 20; ++j) {
            const float a = 1.3f + 0.02f * i, b = 1.3f + 0.02f * j, h = 0.02f * j;
            c.points.emplace_back(a, b, 0.4f);
            c.points.emplace_back(a, 1.3f, h);
            c.points.emplace_back(1.3f, a, h);
        }
    c.width = static_cast<std::uint32_t>(c.points.size());
    return c;
}

// occupancy's clusters are mapped over the sortie as `mapdiff sequence` maps them: the new cube,
// seen by three scans, is confirmed when the third supports it (n_overlap 2), reported in that
// scan's output only, and the change map then holds the confirmed members, all on the cube; with
// n_overlap 3, or an evidence minimum three scores of at most 1 cannot reach, never.
TEST_F(NodeLogic, OccupancyConfirmsTheNewCubeOverTheSortie) {
    ASSERT_TRUE(io::write_cloud(dir_ / "floor.ply", floor_with(false)).ok());
    auto run = [&](int n_overlap, double evidence) {
        NodeConfig config;
        config.method = "occupancy";
        // The cube's faces are sampled whole, its far side behind its near side on the same
        // rays: no veil filter (as in the sequence test).
        config.settings = {{"reference_origin", "1.5 1.5 1"},
                           {"ground", "false"},
                           {"sigma_azimuth_deg", "0.25"},
                           {"sigma_elevation_deg", "0.25"},
                           {"veil_filter", "false"}};
        config.reference_path = (dir_ / "floor.ply").string();
        config.n_overlap = n_overlap;
        config.evidence = evidence;
        auto node = ChangeNode::create(config, {});
        EXPECT_TRUE(node.ok()) << node.error().message;
        std::vector<ros1::NodeOutput> outs;
        for (int k = 0; node.ok() && k < 3; ++k) {
            PointCloud scan = floor_and_cube();
            for (auto& p : scan.points) p.x() -= 1.0f * k;
            auto out = (*node)->process(scan, Eigen::Isometry3d(Eigen::Translation3d(k, 0, 0)));
            EXPECT_TRUE(out.ok()) << out.error().message;
            if (out.ok()) outs.push_back(std::move(*out));
        }
        return outs;
    };
    const auto two = run(2, -1);
    ASSERT_EQ(two.size(), 3u);
    for (int k = 0; k < 2; ++k) {
        EXPECT_TRUE(two[k].confirmed.empty()) << two[k].confirmed.front();
        EXPECT_EQ(two[k].change_map.size(), 0u);
        EXPECT_FALSE(two[k].clusters.empty());
    }
    ASSERT_FALSE(two[2].confirmed.empty());
    EXPECT_EQ(two[2].confirmed.front().rfind("scan 2: appearing change confirmed (support", 0), 0u)
        << two[2].confirmed.front();
    ASSERT_GT(two[2].change_map.size(), 100u);
    for (const auto& p : two[2].change_map.points) {
        EXPECT_NEAR(p.x(), 1.5, 0.25);
        EXPECT_NEAR(p.y(), 1.5, 0.25);
    }
    for (const auto& [n_overlap, evidence] : {std::pair{3, -1.0}, std::pair{2, 3.5}}) {
        const auto none = run(n_overlap, evidence);
        ASSERT_EQ(none.size(), 3u);
        for (const auto& out : none) {
            EXPECT_TRUE(out.confirmed.empty()) << n_overlap << " " << evidence;
            EXPECT_EQ(out.change_map.size(), 0u);
        }
    }
    NodeConfig bad;
    bad.method = "occupancy";
    bad.reference_path = (dir_ / "floor.ply").string();
    bad.n_overlap = 0;
    auto refused = ChangeNode::create(bad, {});
    ASSERT_FALSE(refused.ok());
    EXPECT_NE(refused.error().message.find("n_overlap"), std::string::npos);
    bad.n_overlap = 2;
    bad.seen_in_place = 1.5;
    auto out_of_range = ChangeNode::create(bad, {});
    ASSERT_FALSE(out_of_range.ok());
    EXPECT_EQ(out_of_range.error().message, "change_map: max_seen_in_place must be in [0, 1]");
}

// ~seen_in_place has the effect of `mapdiff sequence --seen-in-place` on the plate sortie
// (plate_sortie_test_util.hpp): the same confirmation lines at the same scans and the same change
// map as the CLI, at 1 (presence off: the plate, gone in scans 1 to 3, confirmed at scan 3) and
// at 0.5 (never mapped: scan 0 saw it in place); ~retire_after_scans is refused below 0.
TEST_F(NodeLogic, SeenInPlaceMapsAsTheCliDoes) {
    const std::vector<PointCloud> scans = test::write_plate_sortie(dir_ / "plate");
    for (const std::string seen : {"1", "0.5"}) {
        fs::remove_all(dir_ / "plate" / "out");
        const test::CliRun cli =
            test::run_cli(test::plate_sequence_args(dir_ / "plate", seen), dir_);
        ASSERT_EQ(cli.exit_code, 0) << cli.err;
        NodeConfig config;
        config.method = "occupancy";
        for (const auto& kv : test::kPlateSettings) config.settings.emplace_back(kv[0], kv[1]);
        config.reference_path = (dir_ / "plate" / "ref.ply").string();
        config.seen_in_place = std::stod(seen);
        auto node = ChangeNode::create(config, {});
        ASSERT_TRUE(node.ok()) << node.error().message;
        std::string lines;
        PointCloud change_map;
        for (const PointCloud& scan : scans) {
            auto out = (*node)->process(scan, Eigen::Isometry3d::Identity());
            ASSERT_TRUE(out.ok()) << out.error().message;
            for (const std::string& line : out->confirmed) lines += line + "\n";
            change_map = out->change_map;
        }
        EXPECT_EQ(lines, test::slurp(dir_ / "plate" / "out" / "changes.log")) << seen;
        auto theirs = io::read_cloud(dir_ / "plate" / "out" / "change_map.ply");
        ASSERT_TRUE(theirs.ok()) << theirs.error().message;
        EXPECT_EQ(change_map.points, theirs->points) << seen;
        if (seen == "1") {
            EXPECT_NE(lines.find("scan 3: disappearing change confirmed"), std::string::npos)
                << lines;
            EXPECT_EQ(change_map.size(), 24u);  // three sightings of the plate's 8 voxels
        } else {
            EXPECT_EQ(lines, "");
            EXPECT_EQ(change_map.size(), 0u);
        }
    }
    NodeConfig bad;
    bad.method = "occupancy";
    bad.reference_path = (dir_ / "plate" / "ref.ply").string();
    bad.retire_after_scans = -1;
    auto refused = ChangeNode::create(bad, {});
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().message, "change_map: retire_after_scans must be >= 0");
}

// ~align icp: each cloud of a simulated sortie, given with its estimated pose (7 cm off), is
// judged in its aligned pose, which is the true one; an unknown aligner or a model file is an
// error.
TEST_F(NodeLogic, AlignCorrectsTheGivenPose) {
    const test::CliRun sim = test::run_cli(
        "simulate --scenario office --seed 2 --output " + (dir_ / "sim").string(), dir_);
    ASSERT_EQ(sim.exit_code, 0) << sim.err;
    auto given = io::read_trajectory(dir_ / "sim" / "poses.txt");
    auto truth = io::read_trajectory(dir_ / "sim" / "poses_true.txt");
    ASSERT_TRUE(given.ok() && truth.ok());
    NodeConfig config;
    config.reference_path = (dir_ / "sim" / "reference.ply").string();
    config.align = "icp";
    auto node = ChangeNode::create(config, {});
    ASSERT_TRUE(node.ok()) << node.error().message;
    for (std::size_t i = 0; i < given->size(); ++i) {
        char name[32];
        std::snprintf(name, sizeof name, "%06zu.ply", i);
        auto scan = io::read_cloud(dir_ / "sim" / "scans" / name);
        ASSERT_TRUE(scan.ok());
        auto out = (*node)->process(*scan, (*given)[i].pose);
        ASSERT_TRUE(out.ok()) << out.error().message;
        ASSERT_TRUE(out->alignment.has_value());
        EXPECT_TRUE(out->alignment->used) << out->alignment->result.message;
        const Eigen::Vector3d t = (*truth)[i].pose.translation();
        EXPECT_LT((out->alignment->pose.translation() - t).norm(), 0.02) << name;
        EXPECT_GT(((*given)[i].pose.translation() - t).norm(), 0.02) << name;  // it was off
    }
    config.align = "sgd";
    EXPECT_FALSE(ChangeNode::create(config, {}).ok());
    config.align = "icp";
    config.reference_path.clear();
    config.model_path = (dir_ / "none.model").string();
    auto with_model = ChangeNode::create(config, {});
    ASSERT_FALSE(with_model.ok());
    EXPECT_NE(with_model.error().message.find("align needs a reference"), std::string::npos);
}

// ~model: a model saved by `detect --save-model` serves like the reference it was built from.
TEST_F(NodeLogic, ASavedModelGivesTheSameVerdicts) {
    auto detector = make_detector("ndt-sdp", {});
    ASSERT_TRUE(detector.ok());
    auto model = (*detector)->build(floor_with(true, 0.3f), {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    ASSERT_TRUE((*detector)->save_model(**model, dir_ / "m.ndt").ok());
    NodeConfig by_reference, by_model;
    by_reference.method = by_model.method = "ndt-sdp";
    by_reference.reference_path = (dir_ / "ref.ply").string();
    by_model.model_path = (dir_ / "m.ndt").string();
    auto a = ChangeNode::create(by_reference, {});
    auto b = ChangeNode::create(by_model, {});
    ASSERT_TRUE(a.ok()) << a.error().message;
    ASSERT_TRUE(b.ok()) << b.error().message;
    const PointCloud scan = floor_with(true);
    auto ra = (*a)->process(scan, Eigen::Isometry3d::Identity());
    auto rb = (*b)->process(scan, Eigen::Isometry3d::Identity());
    ASSERT_TRUE(ra.ok()) << ra.error().message;
    ASSERT_TRUE(rb.ok()) << rb.error().message;
    EXPECT_GT(ra->changed, 0u);
    EXPECT_EQ(ra->changed, rb->changed);
    EXPECT_EQ(ra->appeared.field("change")->bytes, rb->appeared.field("change")->bytes);
    EXPECT_EQ(ra->appeared.field("score")->bytes, rb->appeared.field("score")->bytes);
}

namespace {

// A process group started with setsid, ended with SIGINT to the group, then SIGKILL.
struct Background {
    pid_t group = -1;
    ~Background() {
        if (group <= 0) return;
        ::kill(-group, SIGINT);
        for (int i = 0; i < 50 && ::kill(-group, 0) == 0; ++i)
            std::this_thread::sleep_for(std::chrono::milliseconds(100));
        ::kill(-group, SIGKILL);
    }
};

// The command's output goes to pid_file with ".log" appended.
pid_t start(const std::string& command, const fs::path& pid_file) {
    std::string line("setsid sh -c 'echo $$ > ");
    line.append(pid_file.string())
        .append("; exec ")
        .append(command)
        .append("' >")
        .append(pid_file.string())
        .append(".log 2>&1 &");
    if (std::system(line.c_str()) != 0) return -1;
    for (int i = 0; i < 50; ++i) {
        std::ifstream in(pid_file);
        pid_t pid = -1;
        if (in >> pid && pid > 0) return pid;
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return -1;
}

}  // namespace

TEST_F(NodeLogic, LiveNodePublishesTheAppearedPoints) {
    if (!fs::exists("/usr/bin/roscore")) GTEST_SKIP() << "roscore is not installed";
    const int port = 20000 + static_cast<int>(::getpid() % 20000);
    const std::string master = "http://localhost:" + std::to_string(port);
    ::setenv("ROS_MASTER_URI", master.c_str(), 1);
    ::setenv("ROS_HOSTNAME", "localhost", 1);
    ::setenv("ROS_HOME", dir_.c_str(), 1);
    ::setenv("ROS_LOG_DIR", (dir_ / "log").c_str(), 1);
    Background core, node;
    core.group = start("/usr/bin/roscore -p " + std::to_string(port), dir_ / "core.pid");
    ASSERT_GT(core.group, 0);
    int argc = 0;
    ros::init(argc, nullptr, "mapdiff_node_test",
              ros::init_options::AnonymousName | ros::init_options::NoSigintHandler);
    bool up = false;
    for (int i = 0; i < 300 && !up; ++i) {
        up = ros::master::check();
        if (!up) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(up) << "roscore did not come up on " << master;
    node.group =
        start(std::string(MAPDIFF_NODE) +
                  " _method:=c2c _threshold_m:=0.5 _set:=threshold_m=0.1 _pose_topic:=/pose"
                  " _reference:=" +
                  (dir_ / "ref.ply").string() + " points:=/cloud",
              dir_ / "node.pid");
    ASSERT_GT(node.group, 0);

    ros::NodeHandle nh;
    std::optional<PointCloud> received;
    std::string received_frame;
    auto sub = nh.subscribe<mapdiff::ros1::PointCloud2>(
        "/mapdiff_node/appeared", 1, [&](const mapdiff::ros1::PointCloud2::ConstPtr& m) {
            auto c = mapdiff::ros1::from_msg(*m, "appeared");
            received_frame = mapdiff::ros1::to_std(m->header.frame_id);
            if (c) received = std::move(c).value();
        });
    auto pub = nh.advertise<mapdiff::ros1::PointCloud2>("/cloud", 1, true);
    auto pose_pub = nh.advertise<mapdiff::ros1::PoseStamped>("/pose", 10, true);
    // The cloud is stored in a sensor frame 1 m along x from the map; the pose adds that back.
    PointCloud in_sensor = floor_with(true);
    for (auto& p : in_sensor.points) p.x() -= 1.0f;
    auto msg = mapdiff::ros1::to_msg(in_sensor);
    ASSERT_TRUE(msg.ok());
    msg->header.frame_id = "velodyne";
    mapdiff::ros1::PoseStamped pose;
    pose.header.frame_id = "map";
    pose.pose.position.x = 1.0;
    pose.pose.orientation.w = 1.0;
    // ~appeared is not latched: publish only once every connection stands (the node needs its
    // reference built first), and again every 5 s in case the first output went out before our
    // subscriber was connected.
    int last_sent = -1000;
    for (int i = 0; i < 600 && !received; ++i) {
        const bool connected = sub.getNumPublishers() > 0 && pub.getNumSubscribers() > 0 &&
                               pose_pub.getNumSubscribers() > 0;
        if (connected && i - last_sent >= 50) {
            pose.header.stamp = msg->header.stamp = ros::Time::now();
            pose_pub.publish(pose);
            std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the pose first
            pub.publish(*msg);
            last_sent = i;
        }
        ros::spinOnce();
        std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    ASSERT_TRUE(received) << "no message on /mapdiff_node/appeared within 60 s; the node said:\n"
                          << test::slurp(dir_ / "node.pid.log");
    EXPECT_EQ(received->size(), msg->width);
    EXPECT_EQ(received_frame, "map");
    EXPECT_NEAR(received->points.back().x(), 1.68f, 1e-5);  // the box top, in the map frame
    // ~set comes after the parameter by name: at 0.5 m the box top, 0.4 m up, would not count.
    EXPECT_EQ(count_flags(*received), 400u);
    ros::shutdown();
}
