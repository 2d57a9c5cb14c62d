// `mapdiff sequence --bag` on a bag written here from a simulated sortie (`mapdiff simulate`),
// against the oracle `mapdiff sequence --scans DIR --poses FILE` on the same files: the same
// per-scan change and score, the same change map, for every pose source (PoseStamped, Odometry,
// TransformStamped topics, a TUM file matched by stamp, a late pose taken as the nearest), and
// bad bags giving one error line and no output.
//
// The bag is written with rosbag and clouds packed here by hand (not with cloud_msg.hpp), so the
// reader is checked against an independent writer.

#include <gtest/gtest.h>
#include <rosbag/bag.h>
#include <std_msgs/String.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_test_util.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "ros_msgs.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;
using namespace mapdiff::ros1;

namespace {

struct TumLine {
    double t, x, y, z, qx, qy, qz, qw;
};

std::vector<TumLine> read_tum(const fs::path& file) {
    std::ifstream in(file);
    std::vector<TumLine> lines;
    for (std::string line; std::getline(in, line);) {
        if (line.empty() || line[0] == '#') continue;
        std::istringstream s(line);
        TumLine l{};
        s >> l.t >> l.x >> l.y >> l.z >> l.qx >> l.qy >> l.qz >> l.qw;
        lines.push_back(l);
    }
    return lines;
}

std::uint8_t datatype(ScalarType t) {
    switch (t) {
        case ScalarType::Int8:
            return PointField::INT8;
        case ScalarType::UInt8:
            return PointField::UINT8;
        case ScalarType::Int16:
            return PointField::INT16;
        case ScalarType::UInt16:
            return PointField::UINT16;
        case ScalarType::Int32:
            return PointField::INT32;
        case ScalarType::UInt32:
            return PointField::UINT32;
        case ScalarType::Float32:
            return PointField::FLOAT32;
        default:
            return PointField::FLOAT64;
    }
}

// x y z float32 then every field, each point padded to 4 bytes, as a driver would.
PointCloud2 pack(const PointCloud& c, double stamp) {
    PointCloud2 msg;
    msg.header.stamp = ros::Time(stamp);
    msg.header.frame_id = "velodyne";
    std::uint32_t step = 0;
    auto add = [&](const std::string& name, std::uint8_t type, std::uint32_t size) {
        PointField f;
        f.name = to_msg_string(name);
        f.offset = step;
        f.datatype = type;
        f.count = 1;
        msg.fields.push_back(f);
        step += size;
    };
    for (const char* a : {"x", "y", "z"}) add(a, PointField::FLOAT32, 4);
    for (const Field& f : c.fields)
        add(f.name, datatype(f.type), static_cast<std::uint32_t>(scalar_size(f.type)));
    step = (step + 3) / 4 * 4;
    msg.height = 1;
    msg.width = static_cast<std::uint32_t>(c.size());
    msg.point_step = step;
    msg.row_step = step * msg.width;
    msg.data.assign(msg.row_step, 0);
    for (std::size_t i = 0; i < c.size(); ++i) {
        std::uint8_t* p = msg.data.data() + i * step;
        std::memcpy(p, c.points[i].data(), 12);
        for (std::size_t k = 0; k < c.fields.size(); ++k) {
            const std::size_t size = scalar_size(c.fields[k].type);
            std::memcpy(p + msg.fields[k + 3].offset, c.fields[k].bytes.data() + i * size, size);
        }
    }
    return msg;
}

template <class Msg>
void set_pose(Msg& m, const TumLine& l) {
    m.position.x = l.x;
    m.position.y = l.y;
    m.position.z = l.z;
    m.orientation.x = l.qx;
    m.orientation.y = l.qy;
    m.orientation.z = l.qz;
    m.orientation.w = l.qw;
}

constexpr double kT0 = 100.0;  // bag time must be positive; TUM stamps of simulate start at 0

class BagSequence : public ::testing::Test {
  protected:
    // One folder per process: CTest runs each test in its own process, several at once.
    static fs::path dir() {
        return fs::temp_directory_path() /
               std::string("mapdiff_ros_bag_").append(std::to_string(::getpid()));
    }
    static fs::path sim() { return dir() / "sim"; }
    static fs::path bag() { return dir() / "sortie.bag"; }

    static void SetUpTestSuite() {
        fs::remove_all(dir());
        fs::create_directories(dir());
        const test::CliRun r =
            test::run_cli("simulate --scenario office --seed 3 --set sweep_period_s=0.5 --output " +
                              sim().string(),
                          dir());
        ASSERT_EQ(r.exit_code, 0) << r.err;
        write_bag();
    }
    static void TearDownTestSuite() { fs::remove_all(dir()); }

    static void write_bag() {
        const std::vector<TumLine> poses = read_tum(sim() / "poses.txt");
        std::vector<fs::path> scans;
        for (const auto& e : fs::directory_iterator(sim() / "scans")) scans.push_back(e.path());
        std::sort(scans.begin(), scans.end());
        ASSERT_EQ(scans.size(), poses.size());
        ASSERT_GE(scans.size(), 2u);
        std::ofstream shifted(dir() / "poses_bag_clock.txt");
        shifted.precision(17);
        rosbag::Bag b(bag().string(), rosbag::bagmode::Write);
        for (std::size_t i = 0; i < scans.size(); ++i) {
            const TumLine& l = poses[i];
            const double t = kT0 + l.t;
            const ros::Time when(t);
            auto cloud = io::read_cloud(scans[i]);
            ASSERT_TRUE(cloud.ok()) << cloud.error().message;
            ASSERT_EQ(cloud->origin, Eigen::Vector3d::Zero());
            // Poses first, as a recorder interleaves them; the clouds' stamps are their own.
            PoseStamped ps;
            ps.header.stamp = when;
            ps.header.frame_id = "map";
            set_pose(ps.pose, l);
            b.write("/pose", when, ps);
            PoseStamped late = ps;
            late.header.stamp = ros::Time(t + 0.02);
            b.write("/pose_late", late.header.stamp, late);
            Odometry odom;
            odom.header = ps.header;
            odom.child_frame_id = "velodyne";
            set_pose(odom.pose.pose, l);
            b.write("/odom", when, odom);
            TransformStamped tf;
            tf.header = ps.header;
            tf.child_frame_id = "velodyne";
            tf.transform.translation.x = l.x;
            tf.transform.translation.y = l.y;
            tf.transform.translation.z = l.z;
            tf.transform.rotation.x = l.qx;
            tf.transform.rotation.y = l.qy;
            tf.transform.rotation.z = l.qz;
            tf.transform.rotation.w = l.qw;
            b.write("/tf_pose", when, tf);
            b.write("/points", when + ros::Duration(0.001), pack(*cloud, t));
            shifted << t << ' ' << l.x << ' ' << l.y << ' ' << l.z << ' ' << l.qx << ' ' << l.qy
                    << ' ' << l.qz << ' ' << l.qw << '\n';
        }
        std_msgs::String_<Allocator<void>> note;
        note.data = "not a cloud";
        b.write("/note", ros::Time(kT0), note);
        b.close();
    }

    test::CliRun run(const std::string& args) { return test::run_cli(args, dir()); }

    std::string files_args(const std::string& method, const fs::path& out) {
        return "sequence --method " + method + " --reference " +
               (sim() / "reference.ply").string() + " --scans " + (sim() / "scans").string() +
               " --poses " + (sim() / "poses.txt").string() + " --output " + out.string();
    }
    std::string bag_args(const std::string& method, const std::string& poses, const fs::path& out) {
        return "sequence --method " + method + " --reference " +
               (sim() / "reference.ply").string() + " --bag " + bag().string() +
               " --topic /points " + poses + " --output " + out.string();
    }

    // The same points and fields (change, score, ...) in every scan and in the change map.
    void expect_same_results(const fs::path& a, const fs::path& b) {
        std::size_t checked = 0;
        for (const auto& e : fs::directory_iterator(a / "scans")) {
            auto ca = io::read_cloud(e.path());
            auto cb = io::read_cloud(b / "scans" / e.path().filename().replace_extension(".ply"));
            ASSERT_TRUE(ca.ok()) << ca.error().message;
            ASSERT_TRUE(cb.ok()) << cb.error().message;
            expect_same_cloud(*ca, *cb, e.path().filename().string());
            ++checked;
        }
        EXPECT_GE(checked, 2u);
        auto ma = io::read_cloud(a / "change_map.ply");
        auto mb = io::read_cloud(b / "change_map.ply");
        ASSERT_TRUE(ma.ok() && mb.ok());
        EXPECT_GT(ma->size(), 0u);
        expect_same_cloud(*ma, *mb, "change_map.ply");
        std::ifstream sa(a / "summary.json"), sb(b / "summary.json");
        const auto ja = nlohmann::json::parse(sa), jb = nlohmann::json::parse(sb);
        // The test can fail: something is flagged on one side. (ndt-class's votes leave these
        // sparse scans' new side empty since its containment rule, its gone side is not.)
        std::size_t flagged = ja["totals"]["changed"].get<std::size_t>();
        for (std::size_t k = 0; k < ja["scans"].size(); ++k) {
            flagged += ja["scans"][k].value("reference_changed", std::size_t{0});
            EXPECT_EQ(ja["scans"][k].value("reference_changed", std::size_t{0}),
                      jb["scans"][k].value("reference_changed", std::size_t{0}));
        }
        EXPECT_GT(flagged, 0u);
        EXPECT_EQ(ja["totals"]["changed"], jb["totals"]["changed"]);
        EXPECT_EQ(ja["change_map"]["changed"], jb["change_map"]["changed"]);
    }
    static void expect_same_cloud(const PointCloud& a,
                                  const PointCloud& b,
                                  const std::string& what) {
        ASSERT_EQ(a.size(), b.size()) << what;
        EXPECT_EQ(a.points, b.points) << what;
        ASSERT_NE(a.field("change"), nullptr) << what;
        ASSERT_EQ(a.fields.size(), b.fields.size()) << what;
        for (const Field& f : a.fields) {  // change, score, the method's and the scan's own
            const Field* g = b.field(f.name);
            ASSERT_NE(g, nullptr) << what << " " << f.name;
            EXPECT_EQ(f.type, g->type) << what << " " << f.name;
            EXPECT_EQ(f.bytes, g->bytes) << what << " " << f.name;
        }
    }
    void expect_error(const std::string& args, const std::vector<std::string>& words) {
        const fs::path out = dir() / "bad_out";
        const test::CliRun r = run(args + " --output " + out.string());
        EXPECT_EQ(r.exit_code, 1) << args;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
        for (const std::string& w : words) EXPECT_NE(r.err.find(w), std::string::npos) << r.err;
        EXPECT_FALSE(fs::exists(out)) << args;
    }
    std::string bad_args(const std::string& rest) {
        return "sequence --method c2c --reference " + (sim() / "reference.ply").string() + " " +
               rest;
    }
};

}  // namespace

TEST_F(BagSequence, C2cFromPoseTopicEqualsFilesAndPoses) {
    const fs::path files = dir() / "c2c_files", from_bag = dir() / "c2c_bag";
    auto r = run(files_args("c2c", files));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    r = run(bag_args("c2c", "--pose-topic /pose", from_bag));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_same_results(files, from_bag);
    std::ifstream s(from_bag / "summary.json");
    const auto j = nlohmann::json::parse(s);
    EXPECT_NEAR(j["scans"][1]["stamp"].get<double>(), kT0 + read_tum(sim() / "poses.txt")[1].t,
                1e-6);
}

TEST_F(BagSequence, NdtClassVotingFromBagEqualsFilesAndPoses) {
    const fs::path files = dir() / "ndt_files", from_bag = dir() / "ndt_bag";
    auto r = run(files_args("ndt-class", files));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    r = run(bag_args("ndt-class", "--pose-topic /odom", from_bag));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_same_results(files, from_bag);
}

// --align goes through the same loop for a bag: the same aligned poses and results as from files.
TEST_F(BagSequence, AlignFromBagEqualsFilesAndPoses) {
    const fs::path files = dir() / "align_files", from_bag = dir() / "align_bag";
    auto r = run(files_args("c2c", files) + " --align icp");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    r = run(bag_args("c2c", "--pose-topic /pose", from_bag) + " --align icp");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    expect_same_results(files, from_bag);
    std::ifstream sa(files / "summary.json"), sb(from_bag / "summary.json");
    const auto ja = nlohmann::json::parse(sa), jb = nlohmann::json::parse(sb);
    ASSERT_EQ(ja["scans"].size(), jb["scans"].size());
    EXPECT_EQ(jb["alignment"]["method"], "icp");
    EXPECT_EQ(ja["alignment"]["converged"], jb["alignment"]["converged"]);
    for (std::size_t i = 0; i < ja["scans"].size(); ++i)
        for (int k = 0; k < 7; ++k)
            EXPECT_NEAR(ja["scans"][i]["pose_used"][k].get<double>(),
                        jb["scans"][i]["pose_used"][k].get<double>(), 1e-6)
                << "scan " << i;
}

TEST_F(BagSequence, EveryPoseSourceGivesTheSameResult) {
    const fs::path files = dir() / "src_files";
    ASSERT_EQ(run(files_args("c2c", files)).exit_code, 0);
    const std::string sources[] = {"--pose-topic /tf_pose",
                                   "--poses " + (dir() / "poses_bag_clock.txt").string(),
                                   "--pose-topic /pose_late"};  // 20 ms late: the nearest
    int k = 0;
    for (const std::string& s : sources) {
        const fs::path out = dir() / ("src_" + std::to_string(k++));
        const auto r = run(bag_args("c2c", s, out));
        ASSERT_EQ(r.exit_code, 0) << s << ": " << r.err;
        expect_same_results(files, out);
    }
}

TEST_F(BagSequence, BadBagsGiveOneLineAndNoOutput) {
    const std::string b = bag().string();
    std::ofstream(dir() / "text.bag") << "this is not a bag\n";
    expect_error(
        bad_args("--bag " + (dir() / "text.bag").string() + " --topic /points --pose-topic /pose"),
        {"text.bag", "not a readable ROS bag"});
    expect_error(
        bad_args("--bag " + (dir() / "none.bag").string() + " --topic /points --pose-topic /pose"),
        {"none.bag", "no such file"});
    expect_error(bad_args("--bag " + b + " --topic /lidar --pose-topic /pose"),
                 {b, "no messages on topic /lidar", "/points (sensor_msgs/PointCloud2)"});
    expect_error(bad_args("--bag " + b + " --topic /note --pose-topic /pose"),
                 {b, "topic /note holds std_msgs/String, not sensor_msgs/PointCloud2"});
    expect_error(bad_args("--bag " + b + " --topic /points --pose-topic /gps"),
                 {b, "no messages on topic /gps"});
    expect_error(bad_args("--bag " + b + " --topic /points --pose-topic /points"),
                 {b, "holds sensor_msgs/PointCloud2, not a pose"});
    expect_error(bad_args("--bag " + b + " --topic /points"), {b, "--pose-topic or --poses"});
    expect_error(bad_args("--bag " + b + " --pose-topic /pose"), {b, "--topic"});
    // The late poses are 20 ms off: outside a 10 ms tolerance.
    expect_error(
        bad_args("--bag " + b + " --topic /points --pose-topic /pose_late --pose-tolerance 0.01"),
        {b, "/pose_late", "scan 0 of /points", "no pose within 0.01 s"});
    // Stamps of the simulation's own file (0, 0.5, ...) are 100 s from the bag's.
    expect_error(
        bad_args("--bag " + b + " --topic /points --poses " + (sim() / "poses.txt").string()),
        {"poses.txt", "no pose within"});
}
