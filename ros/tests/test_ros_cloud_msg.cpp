// The PointCloud2 conversion (cloud_msg.hpp) against ROS's own Python implementation
// (sensor_msgs.point_cloud2 create_cloud / read_points through rosbag, pc2_tool.py) in both
// directions, round trips of every scalar type and of organized clouds with NaN points, float64
// coordinates, numbered and padding fields, big-endian data and malformed messages.

#include <gtest/gtest.h>
#include <rosbag/bag.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <nlohmann/json.hpp>

#include "bag_reader.hpp"
#include "cli_test_util.hpp"
#include "cloud_msg.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;
using mapdiff::ros1::from_msg;
using mapdiff::ros1::PointCloud2;
using mapdiff::ros1::PointField;
using mapdiff::ros1::to_msg;

namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

void add_field(PointCloud2& msg,
               const std::string& name,
               std::uint32_t offset,
               std::uint8_t type,
               std::uint32_t count = 1) {
    PointField f;
    f.name = ros1::to_msg_string(name);
    f.offset = offset;
    f.datatype = type;
    f.count = count;
    msg.fields.push_back(f);
}

// The layout a Velodyne driver publishes: x y z, 4 bytes of padding, intensity (float32) and
// ring (uint16), 24 bytes a point; point 1 is NaN.
PointCloud2 velodyne_like() {
    PointCloud2 msg;
    add_field(msg, "x", 0, PointField::FLOAT32);
    add_field(msg, "y", 4, PointField::FLOAT32);
    add_field(msg, "z", 8, PointField::FLOAT32);
    add_field(msg, "intensity", 16, PointField::FLOAT32);
    add_field(msg, "ring", 20, PointField::UINT16);
    msg.height = 1;
    msg.width = 3;
    msg.point_step = 24;
    msg.row_step = 72;
    msg.data.assign(72, 0);
    const float xs[3] = {1.5f, kNaN, -2.25f};
    for (int i = 0; i < 3; ++i) {
        std::uint8_t* p = msg.data.data() + 24 * i;
        const float v[4] = {xs[i], 0.5f * static_cast<float>(i), 3.0f,
                            10.0f * static_cast<float>(i)};
        std::memcpy(p, v, 12);
        std::memcpy(p + 16, v + 3, 4);
        const auto ring = static_cast<std::uint16_t>(7 + i);
        std::memcpy(p + 20, &ring, 2);
    }
    return msg;
}

template <class T>
std::vector<T> values(const PointCloud& c, const std::string& name) {
    const Field* f = c.field(name);
    if (!f) return {};
    auto s = f->as<T>();
    return {s.begin(), s.end()};
}

void expect_velodyne_values(const PointCloud& cloud) {
    ASSERT_EQ(cloud.size(), 3u);
    EXPECT_EQ(cloud.points[0], Eigen::Vector3f(1.5f, 0.0f, 3.0f));
    EXPECT_TRUE(std::isnan(cloud.points[1].x()));  // kept in place, as the file readers do
    EXPECT_EQ(cloud.points[1].y(), 0.5f);
    EXPECT_EQ(cloud.points[2], Eigen::Vector3f(-2.25f, 1.0f, 3.0f));
    EXPECT_EQ(cloud.origin, Eigen::Vector3d::Zero());
    ASSERT_EQ(cloud.fields.size(), 2u);  // the padding is no field
    EXPECT_EQ(cloud.fields[0].name, "intensity");
    EXPECT_EQ(cloud.fields[0].type, ScalarType::Float32);
    EXPECT_EQ(values<float>(cloud, "intensity"), (std::vector<float>{0, 10, 20}));
    ASSERT_NE(cloud.field("ring"), nullptr);
    EXPECT_EQ(cloud.field("ring")->type, ScalarType::UInt16);
    EXPECT_EQ(values<std::uint16_t>(cloud, "ring"), (std::vector<std::uint16_t>{7, 8, 9}));
}

std::string python_tool(const std::string& args) {
    return std::string("/usr/bin/python3 ") + MAPDIFF_PC2_TOOL + " " + args;
}

}  // namespace

TEST(CloudMsg, ReadsADriverLayout) {
    auto cloud = from_msg(velodyne_like(), "m");
    ASSERT_TRUE(cloud.ok()) << cloud.error().message;
    expect_velodyne_values(*cloud);
}

TEST(CloudMsg, ReadsWhatRosPythonWrites) {
    const fs::path dir = test::fresh_test_dir("mapdiff_ros_pc2_");
    const fs::path bag = dir / "python.bag";
    ASSERT_EQ(std::system(python_tool(std::string("write ").append(bag.string())).c_str()), 0);
    auto clouds = ros1::BagClouds::open(bag, "/points");
    ASSERT_TRUE(clouds.ok()) << clouds.error().message;
    ASSERT_EQ(clouds->size(), 1u);
    EXPECT_DOUBLE_EQ(clouds->stamps()[0], 12.5);
    EXPECT_EQ(clouds->frames()[0], "velodyne");
    auto cloud = clouds->cloud(0);
    ASSERT_TRUE(cloud.ok()) << cloud.error().message;
    expect_velodyne_values(*cloud);
    fs::remove_all(dir);
}

TEST(CloudMsg, RosPythonReadsWhatWeWrite) {
    PointCloud c;
    c.points = {{1.5f, -0.25f, 3.0f}, {kNaN, kNaN, kNaN}, {0.125f, 2.0f, -1.0f}};
    c.width = 3;
    c.add_field("change", ScalarType::UInt8).as<std::uint8_t>()[2] = 1;
    c.add_field("score", ScalarType::Float32).as<float>()[2] = 0.75f;
    c.add_field("ring", ScalarType::Int16).as<std::int16_t>()[0] = -3;
    auto msg = to_msg(c);
    ASSERT_TRUE(msg.ok()) << msg.error().message;
    msg->header.frame_id = "map";
    msg->header.stamp = ros::Time(5);
    const fs::path dir = test::fresh_test_dir("mapdiff_ros_pc2_");
    const fs::path bag = dir / "ours.bag";
    {
        rosbag::Bag b(bag.string(), rosbag::bagmode::Write);
        b.write("/appeared", ros::Time(5), *msg);
    }
    const std::string read = python_tool(std::string("read ").append(bag.string()))
                                 .append(" /appeared > ")
                                 .append((dir / "read.json").string());
    ASSERT_EQ(std::system(read.c_str()), 0);
    const auto j = nlohmann::json::parse(test::slurp(dir / "read.json"));
    EXPECT_EQ(j["fields"], (nlohmann::json{"x", "y", "z", "change", "score", "ring"}));
    EXPECT_EQ(j["types"], (nlohmann::json{7, 7, 7, 2, 7, 3}));
    EXPECT_EQ(j["points"][0], (nlohmann::json{1.5, -0.25, 3.0, 0, 0.0, -3}));
    EXPECT_TRUE(j["points"][1][0].is_null());
    EXPECT_EQ(j["points"][2], (nlohmann::json{0.125, 2.0, -1.0, 1, 0.75, 0}));
    fs::remove_all(dir);
}

TEST(CloudMsg, EveryScalarTypeRoundTripsAndOrganizedShapeStays) {
    PointCloud c;
    c.width = 3;
    c.height = 2;
    for (int i = 0; i < 6; ++i) c.points.emplace_back(0.1f * i, -0.2f * i, 1e-3f * i);
    c.points[4] = Eigen::Vector3f::Constant(kNaN);
    const ScalarType types[] = {ScalarType::Int8,    ScalarType::UInt8,  ScalarType::Int16,
                                ScalarType::UInt16,  ScalarType::Int32,  ScalarType::UInt32,
                                ScalarType::Float32, ScalarType::Float64};
    for (ScalarType t : types) {
        Field& f = c.add_field(std::string(scalar_name(t)), t);
        const bool is_unsigned =
            t == ScalarType::UInt8 || t == ScalarType::UInt16 || t == ScalarType::UInt32;
        for (std::size_t i = 0; i < 6; ++i) f.set(i, 3.0 * i - (is_unsigned ? 0.0 : 7.0) + 0.25);
    }
    auto msg = to_msg(c);
    ASSERT_TRUE(msg.ok()) << msg.error().message;
    EXPECT_EQ(msg->width, 3u);
    EXPECT_EQ(msg->height, 2u);
    EXPECT_FALSE(msg->is_dense);
    // Packed in field order: x y z (12 bytes), int8 at 12, uint8 at 13, int16 at 14.
    EXPECT_EQ(msg->fields[5].offset, 14u);
    std::int16_t i16 = 0;
    std::memcpy(&i16, msg->data.data() + 5 * msg->point_step + 14, 2);
    EXPECT_EQ(i16, 8);  // 3 * 5 - 7, the 0.25 truncated
    auto back = from_msg(*msg, "m");
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_EQ(back->width, 3u);
    EXPECT_EQ(back->height, 2u);
    for (std::size_t i = 0; i < 6; ++i)
        if (i != 4) {
            EXPECT_EQ(back->points[i], c.points[i]);
        }
    EXPECT_TRUE(std::isnan(back->points[4].z()));
    ASSERT_EQ(back->fields.size(), c.fields.size());
    for (std::size_t k = 0; k < c.fields.size(); ++k) {
        EXPECT_EQ(back->fields[k].name, c.fields[k].name);
        EXPECT_EQ(back->fields[k].type, c.fields[k].type);
        EXPECT_EQ(back->fields[k].bytes, c.fields[k].bytes) << c.fields[k].name;
    }
}

TEST(CloudMsg, Int64FieldsBecomeFloat64) {
    PointCloud c;
    c.points = {{0, 0, 0}, {1, 1, 1}};
    c.width = 2;
    Field& f = c.add_field("stamp_ns", ScalarType::Int64);
    f.as<std::int64_t>()[1] = 123456789012LL;
    auto msg = to_msg(c);
    ASSERT_TRUE(msg.ok());
    auto back = from_msg(*msg, "m");
    ASSERT_TRUE(back.ok());
    ASSERT_EQ(back->field("stamp_ns")->type, ScalarType::Float64);
    EXPECT_EQ(back->field("stamp_ns")->get(1), 123456789012.0);
}

TEST(CloudMsg, Float64CoordinatesKeepUtmPrecision) {
    PointCloud c;
    c.origin = {512345.0, 5412345.0, 300.0};
    c.points = {{0.001f, -0.002f, 0.5f}, {12.25f, 3.5f, -1.0f}};
    c.width = 2;
    auto msg = to_msg(c);
    ASSERT_TRUE(msg.ok());
    ASSERT_EQ(msg->fields[0].datatype, PointField::FLOAT64);
    double x = 0;
    std::memcpy(&x, msg->data.data(), 8);
    EXPECT_EQ(x, 512345.0 + static_cast<double>(0.001f));  // world coordinates, exact
    auto back = from_msg(*msg, "m");
    ASSERT_TRUE(back.ok());
    for (std::size_t i = 0; i < 2; ++i) EXPECT_LT((back->world(i) - c.world(i)).norm(), 1e-5) << i;
    EXPECT_GT(back->origin.x(), 5e5);  // a local origin, so the float32 points stay small
}

TEST(CloudMsg, FieldsWithCountBecomeNumberedAndPaddingIsSkipped) {
    PointCloud2 msg;
    msg.height = 1;
    msg.width = 2;
    add_field(msg, "x", 0, PointField::FLOAT32);
    add_field(msg, "y", 4, PointField::FLOAT32);
    add_field(msg, "z", 8, PointField::FLOAT32);
    add_field(msg, "", 12, PointField::FLOAT32);  // unnamed padding
    add_field(msg, "normal", 16, PointField::FLOAT32, 3);
    msg.point_step = 28;
    msg.row_step = 56;
    msg.data.assign(56, 0);
    const float n1[3] = {0.0f, 0.6f, 0.8f};
    std::memcpy(msg.data.data() + 28 + 16, n1, sizeof n1);
    auto cloud = from_msg(msg, "m");
    ASSERT_TRUE(cloud.ok()) << cloud.error().message;
    ASSERT_EQ(cloud->fields.size(), 3u);
    EXPECT_EQ(cloud->fields[0].name, "normal_0");
    EXPECT_EQ(values<float>(*cloud, "normal_2"), (std::vector<float>{0.0f, 0.8f}));
}

TEST(CloudMsg, BigEndianDataIsSwapped) {
    PointCloud2 msg = velodyne_like();
    msg.is_bigendian = true;
    for (std::size_t p = 0; p < 3; ++p) {
        std::uint8_t* base = msg.data.data() + p * msg.point_step;
        for (const auto& f : msg.fields) {
            const std::size_t size = f.datatype == PointField::UINT16 ? 2 : 4;
            std::reverse(base + f.offset, base + f.offset + size);
        }
    }
    auto cloud = from_msg(msg, "m");
    ASSERT_TRUE(cloud.ok());
    EXPECT_EQ(cloud->points[2], Eigen::Vector3f(-2.25f, 1.0f, 3.0f));
    EXPECT_EQ(values<std::uint16_t>(*cloud, "ring"), (std::vector<std::uint16_t>{7, 8, 9}));
}

TEST(CloudMsg, MalformedMessagesGiveOneLineNamingTheMessage) {
    auto expect_error = [](const PointCloud2& msg, const std::string& words) {
        auto cloud = from_msg(msg, "run.bag /points #2");
        ASSERT_FALSE(cloud.ok());
        const std::string& m = cloud.error().message;
        EXPECT_EQ(m.rfind("run.bag /points #2: ", 0), 0u) << m;
        EXPECT_NE(m.find(words), std::string::npos) << m;
        EXPECT_EQ(m.find('\n'), std::string::npos) << m;
    };
    PointCloud2 short_data = velodyne_like();
    short_data.data.resize(short_data.data.size() - 1);
    expect_error(short_data, "data holds");
    PointCloud2 no_z = velodyne_like();
    no_z.fields[2].name.assign(1, 'w');  // not "w": GCC 12 -Wrestrict false positive
    expect_error(no_z, "no 'z' field");
    PointCloud2 bad_type = velodyne_like();
    bad_type.fields[3].datatype = 42;
    expect_error(bad_type, "unknown datatype 42");
    PointCloud2 past = velodyne_like();
    past.fields[4].offset = past.point_step - 1;
    expect_error(past, "reaches past point_step");
    PointCloud2 int_x = velodyne_like();
    int_x.fields[0].datatype = PointField::INT32;
    expect_error(int_x, "x y z must be float32 or float64");
    PointCloud2 step = velodyne_like();
    step.row_step = step.point_step;  // less than width x point_step
    expect_error(step, "row_step");
}
