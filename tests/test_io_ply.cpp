// PLY reading and writing: exact round trips, hand-written files (faces after the vertices, a
// big-endian file built byte by byte), real data re-encoded, and malformed input.

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "mapdiff/io/cloud_io.hpp"
#include "pcd_ply_test_util.hpp"

namespace mapdiff {
namespace {

namespace fs = std::filesystem;
using io::Encoding;
using test::expect_same;
using test::sample_cloud;

constexpr Encoding kEncodings[] = {Encoding::Ascii, Encoding::Binary, Encoding::BinaryBigEndian};

PointCloud parse_ok(std::string_view data) {
    auto cloud = io::parse_ply(data, "test.ply");
    EXPECT_TRUE(cloud.ok()) << cloud.error().message;
    return cloud.ok() ? std::move(cloud).value() : PointCloud{};
}

PointCloud round_trip(const PointCloud& c, Encoding e) {
    auto bytes = io::encode_ply(c, e);
    EXPECT_TRUE(bytes.ok()) << bytes.error().message;
    return bytes.ok() ? parse_ok(*bytes) : PointCloud{};
}

template <class T>
void put_big(std::string& s, T value) {
    char b[sizeof(T)];
    std::memcpy(b, &value, sizeof(T));
    if constexpr (std::endian::native == std::endian::little) std::reverse(b, b + sizeof(T));
    s.append(b, sizeof(T));
}

TEST(Ply, RoundTripIsExactInEveryEncoding) {
    for (const Eigen::Vector3d& origin :
         {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(5e5, 5e6, 100)})
        for (Encoding e : kEncodings) {
            SCOPED_TRACE(testing::Message() << "encoding " << int(e) << " origin " << origin.x());
            const PointCloud c = sample_cloud(origin, false);
            expect_same(c, round_trip(c, e));
        }
}

TEST(Ply, WriterHeader) {
    PointCloud c = sample_cloud(Eigen::Vector3d::Zero(), false);
    std::string file = *io::encode_ply(c, Encoding::Binary);
    EXPECT_EQ(file.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
    EXPECT_NE(file.find("element vertex 12\nproperty float x\nproperty float y\nproperty float z\n"
                        "property float intensity\nproperty uchar label\nproperty ushort ring\n"
                        "property int id\nproperty double time\nproperty char i8\n"
                        "property short i16\nproperty uint u32\nproperty float rgb\nend_header\n"),
              std::string::npos)
        << file.substr(0, 600);
    EXPECT_NE(file.find("comment mapdiff organized 4 3\n"), std::string::npos);
    c.origin = {5e5, 5e6, 100};
    file = *io::encode_ply(c, Encoding::BinaryBigEndian);
    EXPECT_EQ(file.rfind("ply\nformat binary_big_endian 1.0\n", 0), 0u);
    EXPECT_NE(file.find("comment mapdiff origin 500000 5000000 100\n"), std::string::npos);
    EXPECT_NE(file.find("property double x\nproperty double y\nproperty double z\n"),
              std::string::npos);
}

TEST(Ply, ReadsAsciiWithFacesAfterVertices) {
    const PointCloud c = parse_ok(
        "ply\r\n"
        "format ascii 1.0\r\n"
        "comment made by hand\r\n"
        "obj_info nothing\r\n"
        "element vertex 3\r\n"
        "property float x\r\n"
        "property float32 y\r\n"
        "property float z\r\n"
        "property uchar red\r\n"
        "property int16 temp\r\n"
        "element face 2\r\n"
        "property list uchar int vertex_indices\r\n"
        "end_header\r\n"
        "0 0 0 255 -5\r\n"
        "1.5 2.5 -3.5 0 32767\r\n"
        "nan 1e-3 +2 128 0\r\n"
        "3 0 1 2\r\n"
        "3 2 1 0\r\n");
    ASSERT_EQ(c.size(), 3u);
    EXPECT_EQ(c.points[1], Eigen::Vector3f(1.5f, 2.5f, -3.5f));
    EXPECT_TRUE(std::isnan(c.points[2].x()));
    EXPECT_EQ(c.points[2].y(), 1e-3f);
    ASSERT_EQ(c.fields.size(), 2u);
    EXPECT_EQ(c.fields[0].name, "red");
    EXPECT_EQ(c.fields[0].type, ScalarType::UInt8);
    EXPECT_EQ(c.fields[0].as<std::uint8_t>()[0], 255);
    EXPECT_EQ(c.fields[1].type, ScalarType::Int16);
    EXPECT_EQ(c.fields[1].as<std::int16_t>()[1], 32767);
    EXPECT_EQ(c.height, 1u);
    EXPECT_FALSE(c.sensor_pose);
}

TEST(Ply, ReadsHandBuiltBigEndianWithFaces) {
    std::string file =
        "ply\nformat binary_big_endian 1.0\nelement vertex 2\nproperty double x\n"
        "property double y\nproperty double z\nproperty uint32 id\nproperty short s\n"
        "element face 1\nproperty list uchar int vertex_indices\nend_header\n";
    const double xyz[2][3] = {{500000.25, 4000000.5, 10.125}, {500001.75, 4000001.5, 11.0}};
    for (int i = 0; i < 2; ++i) {
        for (double v : xyz[i]) put_big(file, v);
        put_big<std::uint32_t>(file, 0x01020304u + i);
        put_big<std::int16_t>(file, static_cast<std::int16_t>(-300 - i));
    }
    file.push_back(2);
    put_big<std::int32_t>(file, 0);
    put_big<std::int32_t>(file, 1);
    const PointCloud c = parse_ok(file);
    ASSERT_EQ(c.size(), 2u);
    EXPECT_EQ(c.origin, Eigen::Vector3d(500001, 4000001, 11));
    for (int i = 0; i < 2; ++i)
        for (int k = 0; k < 3; ++k) EXPECT_EQ(c.world(i)[k], xyz[i][k]);
    EXPECT_EQ(c.field("id")->as<std::uint32_t>()[1], 0x01020305u);
    EXPECT_EQ(c.field("s")->as<std::int16_t>()[0], -300);
    for (Encoding e : kEncodings) expect_same(c, round_trip(c, e));
}

TEST(Ply, SkipsElementsBeforeTheVertices) {
    std::string head =
        "ply\nformat binary_little_endian 1.0\nelement camera 2\nproperty float f\n"
        "property list uchar ushort ids\nelement vertex 1\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n";
    std::string file = head;
    for (int i = 0; i < 2; ++i) {
        const float f = 9.f;
        file.append(reinterpret_cast<const char*>(&f), 4);
        file.push_back(static_cast<char>(i + 1));
        file.append(2 * (i + 1), '\x07');
    }
    const float p[3] = {1, 2, 3};
    file.append(reinterpret_cast<const char*>(p), 12);
    PointCloud c = parse_ok(file);
    ASSERT_EQ(c.size(), 1u);
    EXPECT_EQ(c.points[0], Eigen::Vector3f(1, 2, 3));
    c = parse_ok(
        "ply\nformat ascii 1.0\nelement camera 2\nproperty float f\n"
        "property list uchar ushort ids\nelement vertex 1\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n9 1 7\n9 2 7 7\n4 5 6\n");
    ASSERT_EQ(c.size(), 1u);
    EXPECT_EQ(c.points[0], Eigen::Vector3f(4, 5, 6));
}

TEST(Ply, WriteErrors) {
    PointCloud c = sample_cloud(Eigen::Vector3d::Zero(), true);
    auto r = io::encode_ply(c, Encoding::Binary);
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.error().message.find("'i64' is int64"), std::string::npos) << r.error().message;
    EXPECT_FALSE(io::encode_ply(sample_cloud({0, 0, 0}, false), Encoding::BinaryCompressed).ok());
    PointCloud empty;
    for (Encoding e : kEncodings) EXPECT_EQ(round_trip(empty, e).size(), 0u);
}

// Speed is measured in bench/bench_io.cpp; here only that a large cloud survives intact.
TEST(Ply, MillionPointsRoundTrip) {
    PointCloud c;
    c.resize(1'000'000);
    Field& red = c.add_field("red", ScalarType::UInt8);
    for (std::size_t i = 0; i < c.size(); ++i) {
        c.points[i] = Eigen::Vector3f(float(i) * 1e-3f, float(i % 1000), -float(i) * 1e-4f);
        red.as<std::uint8_t>()[i] = static_cast<std::uint8_t>(i);
    }
    for (Encoding e : kEncodings) {
        const std::string file = *io::encode_ply(c, e);
        const PointCloud back = parse_ok(file);
        expect_same(c, back);
    }
}

// ---------------------------------------------------------------------------------------------
// Malformed input

void expect_error(std::string_view data, std::string_view problem) {
    auto cloud = io::parse_ply(data, "bad.ply");
    ASSERT_FALSE(cloud.ok()) << "accepted: " << problem;
    const std::string& m = cloud.error().message;
    EXPECT_EQ(m.rfind("bad.ply: ", 0), 0u) << m;
    EXPECT_NE(m.find(problem), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
}

std::string header(std::string_view format, std::string_view count) {
    std::string h = "ply\nformat ";
    h.append(format).append(" 1.0\nelement vertex ").append(count);
    h.append("\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
    return h;
}

TEST(PlyMalformed, FailsWithTheFileNameAndTheProblem) {
    expect_error("", "empty file");
    expect_error("PLY\nformat ascii 1.0\n", "not a PLY file");
    expect_error(std::string("\x7f"
                             "ELF\x02\x01\x01\0\0\0\0",
                             12),
                 "not a PLY file");
    expect_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "no end_header");
    expect_error(
        "ply\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n",
        "no format line");
    expect_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty float16 x\nend_header\n",
                 "unknown type 'float16' of property 'x'");
    expect_error("ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\nend_header\n",
                 "count type 'float'");
    expect_error("ply\nformat ascii 2.0\nproperty float x\nend_header\n",
                 "property before any element");
    expect_error(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        "end_header\n1 2\n",
        "no 'z' field (the file has: x y)");
    expect_error(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nproperty float y\n"
        "property float z\nend_header\n1 2 3\n",
        "field 'x' is int32");
    expect_error("ply\nformat ascii 1.0\nelement face 1\nproperty float x\nend_header\n1\n",
                 "no 'element vertex'");
    expect_error(
        "ply\nformat ascii 1.0\nelement vertex 1\nproperty list uchar float x\n"
        "end_header\n1 2\n",
        "is a list");
    expect_error("ply\nformat zip 1.0\n", "unknown format 'zip'");
    // A line of only a vertical tab once crashed the header parser (found by fuzz_ply).
    expect_error("ply\nformat ascii 1.0\n\v\nend_header\n", "no 'element vertex'");
    expect_error("ply\nformat ascii 1.0\nhello\n", "unexpected header line starting 'hello'");
    expect_error(header("binary_little_endian", "10") + std::string(100, 'a'),
                 "truncated: element 'vertex' promises 10 rows of 12 bytes, file has 100 bytes");
    expect_error(header("binary_big_endian", "4000000000") + std::string(100, 'a'),
                 "promises 4000000000 rows of 12 bytes");
    expect_error(header("ascii", "4000000000") + "1 2 3\n",
                 "truncated: header promises 4000000000 vertices");
    expect_error(header("ascii", "3") + "1 2 3\n4 5 6\n7 8                      ",
                 "the ascii data ends in vertex 2");
    expect_error(header("ascii", "2") + "1 2 3\n4 five 6\n",
                 "vertex 1, property 'y': cannot read 'five' as float32");
    expect_error(
        "ply\nformat binary_little_endian 1.0\nelement face 3\n"
        "property list uchar int vertex_indices\nelement vertex 0\nproperty float x\n"
        "property float y\nproperty float z\nend_header\n\x03\x01",
        "list 'vertex_indices' of face 0 runs past the end");
    expect_error(
        "ply\nformat ascii 1.0\nelement face 3\nproperty list uchar int vertex_indices\n"
        "element vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n3 1 2 3\n-1 2\n",
        "face 1: list length '-1'");
}

TEST(PlyMalformed, EveryPrefixAndFlipIsHandled) {
    const PointCloud c = sample_cloud({5e5, 5e6, 100}, false);
    for (Encoding e : kEncodings) {
        const std::string file = *io::encode_ply(c, e);
        for (std::size_t n = 0; n < file.size(); ++n) {
            auto r = io::parse_ply(std::string_view(file).substr(0, n), "cut.ply");
            if (!r.ok()) {
                EXPECT_EQ(r.error().message.rfind("cut.ply: ", 0), 0u);
            }
        }
        for (std::size_t i = 0; i < file.size(); ++i) {
            std::string bad = file;
            bad[i] = static_cast<char>(bad[i] ^ 0x5a);
            (void)io::parse_ply(bad, "flip.ply");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Real files (PCD from PCL) re-encoded as PLY

TEST(PlyReal, PclFilesSurvivePlyExactly) {
    const fs::path root = MAPDIFF_REAL_DATA;
    if (!fs::exists(root)) GTEST_SKIP() << "real data not found at " << root;
    for (const char* name :
         {"pcl-room/room_scan1.pcd", "fast_gicp-velodyne/251370668.pcd",
          "pcl-kinect-static/frame_20121214T142255.814212.pcd", "pcl-terrain/samp11-utm.pcd"}) {
        SCOPED_TRACE(name);
        const fs::path path = root / name;
        if (!fs::exists(path)) GTEST_SKIP() << "missing " << path;
        auto c = io::parse_pcd(test::slurp(path), path.string());
        ASSERT_TRUE(c.ok()) << c.error().message;
        for (Encoding e : kEncodings) expect_same(*c, round_trip(*c, e));
    }
}

}  // namespace
}  // namespace mapdiff
