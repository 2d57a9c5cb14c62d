// PCD reading and writing: exact round trips, hand-written files with known values, PCL's real
// files, and malformed input that must fail with one clear line.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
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

constexpr Encoding kEncodings[] = {Encoding::Ascii, Encoding::Binary, Encoding::BinaryCompressed};

PointCloud parse_ok(std::string_view data) {
    auto cloud = io::parse_pcd(data, "test.pcd");
    EXPECT_TRUE(cloud.ok()) << cloud.error().message;
    return cloud.ok() ? std::move(cloud).value() : PointCloud{};
}

PointCloud round_trip(const PointCloud& c, Encoding e) {
    auto bytes = io::encode_pcd(c, e);
    EXPECT_TRUE(bytes.ok()) << bytes.error().message;
    return bytes.ok() ? parse_ok(*bytes) : PointCloud{};
}

std::string header_of(const std::string& file) {
    return file.substr(0, file.find("DATA"));
}

TEST(Pcd, RoundTripIsExactInEveryEncoding) {
    for (const Eigen::Vector3d& origin :
         {Eigen::Vector3d::Zero().eval(), Eigen::Vector3d(5e5, 5e6, 100)})
        for (Encoding e : kEncodings) {
            SCOPED_TRACE(testing::Message() << "encoding " << int(e) << " origin " << origin.x());
            const PointCloud c = sample_cloud(origin, true);
            expect_same(c, round_trip(c, e));
        }
}

TEST(Pcd, WritesFloatCoordinatesForZeroOriginAndWorldDoublesOtherwise) {
    PointCloud c = sample_cloud(Eigen::Vector3d::Zero(), false);
    const std::string plain = *io::encode_pcd(c, Encoding::Binary);
    EXPECT_NE(plain.find("TYPE F F F "), std::string::npos);
    EXPECT_NE(plain.find("SIZE 4 4 4 "), std::string::npos);
    EXPECT_NE(plain.find("WIDTH 4\nHEIGHT 3\n"), std::string::npos);
    c.origin = {5e5, 5e6, 100};
    const std::string shifted = *io::encode_pcd(c, Encoding::Ascii);
    EXPECT_NE(shifted.find("# mapdiff origin 500000 5000000 100\n"), std::string::npos);
    EXPECT_NE(shifted.find("SIZE 8 8 8 "), std::string::npos);
    // The first point, in world coordinates, exactly as origin + point in double.
    const std::string data = shifted.substr(shifted.find("DATA ascii\n") + 11);
    const std::string first = data.substr(0, data.find(' '));
    EXPECT_EQ(first, "500000.1000000015");  // shortest text of 5e5 + double(0.1f)
    EXPECT_EQ(std::strtod(first.c_str(), nullptr), 5e5 + double(0.1f));
}

TEST(Pcd, CountGroupsComeBackAsOneField) {
    PointCloud c;
    c.points = {{1, 2, 3}, {4, 5, 6}};
    c.width = 2;
    for (int k = 0; k < 3; ++k)
        test::fill<float>(c, "h_" + std::to_string(k), {float(k), float(10 + k)});
    test::fill<float>(c, "lone_0", {7, 8});
    for (Encoding e : kEncodings) {
        const std::string file = *io::encode_pcd(c, e);
        EXPECT_NE(header_of(file).find("FIELDS x y z h lone_0\n"), std::string::npos) << file;
        EXPECT_NE(header_of(file).find("COUNT 1 1 1 3 1\n"), std::string::npos);
        expect_same(c, parse_ok(file));
    }
}

TEST(Pcd, ReadsHandWrittenAscii) {
    const PointCloud c = parse_ok(
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\n"
        "FIELDS x y z _ rgb normal intensity\n"
        "SIZE 4 4 4 1 4 4 2\n"
        "TYPE F F F U F F U\n"
        "COUNT 1 1 1 1 1 2 1\n"
        "WIDTH 2\n"
        "HEIGHT 1\n"
        "VIEWPOINT 1 2 3 1 0 0 0\n"
        "POINTS 2\n"
        "DATA ascii\n"
        "1.5 -2 3e2 9 4278190080 0.25 -0.5 65535\r\n"
        "\n"
        "nan NaN -nan 0 1.0 inf -inf +7\n");
    ASSERT_EQ(c.size(), 2u);
    EXPECT_EQ(c.points[0], Eigen::Vector3f(1.5f, -2.f, 300.f));
    EXPECT_TRUE(std::isnan(c.points[1].x()) && std::isnan(c.points[1].y()));
    ASSERT_EQ(c.fields.size(), 4u);  // padding skipped, normal split in two
    EXPECT_EQ(c.fields[0].name, "rgb");
    EXPECT_EQ(c.fields[0].type, ScalarType::Float32);
    EXPECT_EQ(c.fields[0].as<std::uint32_t>()[0], 0xff000000u);  // PCL's integer form of rgb
    EXPECT_EQ(c.fields[0].as<float>()[1], 1.0f);                 // older float form
    EXPECT_EQ(c.fields[1].name, "normal_0");
    EXPECT_EQ(c.fields[2].name, "normal_1");
    EXPECT_EQ(c.fields[1].as<float>()[0], 0.25f);
    EXPECT_EQ(c.fields[2].as<float>()[1], -std::numeric_limits<float>::infinity());
    EXPECT_EQ(c.fields[3].type, ScalarType::UInt16);
    EXPECT_EQ(c.fields[3].as<std::uint16_t>()[0], 65535);
    EXPECT_EQ(c.fields[3].as<std::uint16_t>()[1], 7);
    ASSERT_TRUE(c.sensor_pose);
    EXPECT_EQ(c.sensor_pose->translation(), Eigen::Vector3d(1, 2, 3));
}

TEST(Pcd, ReadsHandBuiltBinaryWithPadding) {
    std::string file =
        "VERSION 0.7\nFIELDS x y z _ id\nSIZE 4 4 4 2 4\nTYPE F F F U I\nCOUNT 1 1 1 1 1\n"
        "WIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA binary\n";
    for (int i = 0; i < 2; ++i) {
        const float xyz[3] = {float(i), float(i) + 0.5f, -float(i)};
        const std::int32_t id = -7 * (i + 1);
        file.append(reinterpret_cast<const char*>(xyz), 12).append("\xAB\xCD", 2);
        file.append(reinterpret_cast<const char*>(&id), 4);
    }
    const PointCloud c = parse_ok(file);
    ASSERT_EQ(c.size(), 2u);
    EXPECT_EQ(c.points[1], Eigen::Vector3f(1.f, 1.5f, -1.f));
    ASSERT_EQ(c.fields.size(), 1u);
    EXPECT_EQ(c.fields[0].as<std::int32_t>()[1], -14);
    EXPECT_FALSE(c.sensor_pose);  // identity viewpoint is not kept
}

TEST(Pcd, ReadsOldHeaders) {
    // v0.5: COLUMNS, no SIZE/TYPE/COUNT/WIDTH/HEIGHT/VIEWPOINT.
    PointCloud c = parse_ok("COLUMNS x y z i\nPOINTS 2\nDATA ascii\n1 2 3 4\n5 6 7 8\n");
    ASSERT_EQ(c.size(), 2u);
    EXPECT_EQ(c.width, 2u);
    EXPECT_EQ(c.points[1], Eigen::Vector3f(5, 6, 7));
    ASSERT_EQ(c.fields.size(), 1u);
    EXPECT_EQ(c.fields[0].as<float>()[1], 8.f);
    // v0.6: WIDTH/HEIGHT without POINTS.
    c = parse_ok(
        "VERSION .6\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 2\nDATA ascii\n"
        "1 2 3\nnan nan nan\n");
    EXPECT_EQ(c.size(), 2u);
    EXPECT_EQ(c.height, 2u);
}

TEST(Pcd, DoubleCoordinatesKeepPrecision) {
    const PointCloud c = parse_ok(
        "VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
        "POINTS 3\nDATA ascii\n"
        "500000.123456 5000000.654321 100.5\n"
        "500010.000001 5000020.000002 101.25\n"
        "nan nan nan\n");
    EXPECT_EQ(c.origin, Eigen::Vector3d(500005, 5000010, 101));  // rounded bounding-box centre
    EXPECT_NEAR(c.world(0).x(), 500000.123456, 1e-6);
    EXPECT_NEAR(c.world(0).y(), 5000000.654321, 1e-6);
    EXPECT_NEAR(c.world(1).x(), 500010.000001, 1e-6);
    EXPECT_NEAR(c.world(1).y(), 5000020.000002, 1e-6);
    EXPECT_FALSE(is_finite(c.points[2]));
    for (Encoding e : kEncodings) expect_same(c, round_trip(c, e));
}

TEST(Pcd, WriteRejectsWhatAHeaderCannotHold) {
    PointCloud c;
    c.points = {{1, 2, 3}};
    c.add_field("has space", ScalarType::UInt8);
    EXPECT_FALSE(io::encode_pcd(c, Encoding::Binary).ok());
    c.fields[0].name = "x";
    EXPECT_FALSE(io::encode_pcd(c, Encoding::Binary).ok());
    c.fields[0].name = "ok";
    EXPECT_FALSE(io::encode_pcd(c, Encoding::BinaryBigEndian).ok());
    EXPECT_TRUE(io::encode_pcd(c, Encoding::Binary).ok());
    PointCloud empty;
    for (Encoding e : kEncodings) EXPECT_EQ(round_trip(empty, e).size(), 0u);
}

// Speed is measured in bench/bench_io.cpp; here only that a large cloud survives intact.
TEST(Pcd, MillionPointsRoundTrip) {
    PointCloud c;
    c.resize(1'000'000);
    Field& intensity = c.add_field("intensity", ScalarType::Float32);
    for (std::size_t i = 0; i < c.size(); ++i) {
        c.points[i] = Eigen::Vector3f(float(i) * 1e-3f, float(i % 1000), -float(i) * 1e-4f);
        intensity.as<float>()[i] = float(i % 4096) / 7.f;
    }
    for (Encoding e : kEncodings) {
        const std::string file = *io::encode_pcd(c, e);
        const PointCloud back = parse_ok(file);
        expect_same(c, back);
    }
}

// ---------------------------------------------------------------------------------------------
// Malformed input

void expect_error(std::string_view data, std::string_view problem) {
    auto cloud = io::parse_pcd(data, "bad.pcd");
    ASSERT_FALSE(cloud.ok()) << "accepted: " << problem;
    const std::string& m = cloud.error().message;
    EXPECT_EQ(m.rfind("bad.pcd: ", 0), 0u) << m;
    EXPECT_NE(m.find(problem), std::string::npos) << m;
    EXPECT_EQ(m.find('\n'), std::string::npos) << m;
}

const std::string kHead =
    "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 10\nHEIGHT 1\n"
    "POINTS 10\n";

TEST(PcdMalformed, FailsWithTheFileNameAndTheProblem) {
    expect_error("", "empty file");
    expect_error(kHead + "DATA binary\n" + std::string(100, 'a'),
                 "truncated: header promises 10 points of 12 bytes, file has 100 bytes of data");
    expect_error(kHead +
                     "DATA ascii\n1 2 3\n4 5 6\n7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 "
                     "25 26 27 28 29 30\n",
                 "point 2 has more than");
    expect_error(kHead + "DATA ascii\n1 2 3\n4 5 6\n" + std::string(60, ' '),
                 "truncated: header promises 10 points, the ascii data ends after 2");
    expect_error(kHead + "DATA ascii\n" + std::string(10, '\n') + "1 2\n", "truncated");
    expect_error(kHead +
                     "DATA ascii\n1 2 3\n4 x 6\n7 8 9\n1 2 3\n4 5 6\n7 8 9\n1 2 3\n4 5 6\n7 8 9\n"
                     "1 2 3\n",
                 "point 1, field 'y': cannot read 'x' as float32");
    expect_error(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n",
        "unknown type: field 'z' has TYPE Q");
    expect_error(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 2\nTYPE F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n",
        "unknown type: field 'z' has TYPE F with SIZE 2");
    expect_error(
        "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2\n",
        "no 'z' field (the file has: x y)");
    expect_error(
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F I\nWIDTH 1\nPOINTS 1\nDATA ascii\n1 2 3\n",
        "field 'z' is int32");
    expect_error(std::string("\x89PNG\r\n\x1a\n\0\0\0\rIHDR", 16), "not a PCD header");
    expect_error("VERSION 0.7\nFIELDS x y z\n", "no DATA line");
    expect_error(kHead + "DATA lzma\n", "unknown DATA 'lzma'");
    expect_error("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nDATA ascii\n",
                 "SIZE lists 2 values for 3 FIELDS");
    expect_error("VERSION 0.7\nFIELDS x y z x\nPOINTS 0\nDATA ascii\n", "field 'x' appears twice");
    expect_error("VERSION 0.7\nFIELDS x y z\nWIDTH 5\nHEIGHT 2\nPOINTS 9\nDATA ascii\n",
                 "WIDTH x HEIGHT = 5 x 2 does not match POINTS 9");
    expect_error(
        "VERSION 0.7\nFIELDS x y z\nPOINTS 1\nVIEWPOINT 0 0 0 0 0 0 0\nDATA ascii\n1 2 3\n",
        "VIEWPOINT quaternion");
    expect_error("VERSION 0.7\nFIELDS x y z\nCOUNT 1 1 99999999\nPOINTS 0\nDATA ascii\n",
                 "more than 65536 values per point");
}

TEST(PcdMalformed, AbsurdCountsFailFast) {
    // A hang or a huge allocation here would show as a CTest timeout or a bad_alloc.
    const std::string head =
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 4000000000\nHEIGHT 1\nPOINTS "
        "4000000000\n";
    expect_error(head + "DATA binary\n" + std::string(100, '\0'),
                 "header promises 4000000000 points of 12 bytes, file has 100 bytes of data");
    expect_error(head + "DATA ascii\n1 2 3\n", "truncated: header promises 4000000000 points");
    std::string lying = head + "DATA binary_compressed\n";
    const std::uint32_t sizes[2] = {20, 4000000000u};
    lying.append(reinterpret_cast<const char*>(sizes), 8).append(20, '\0');
    expect_error(lying, "expands to 4000000000 bytes, but the header promises 4000000000 points");
    expect_error("VERSION 0.7\nFIELDS x y z\nWIDTH 4294967295\nHEIGHT 4294967295\nDATA binary\n",
                 "truncated");
}

TEST(PcdMalformed, CorruptCompressedData) {
    const std::string file =
        *io::encode_pcd(sample_cloud({0, 0, 0}, true), Encoding::BinaryCompressed);
    const std::size_t body = file.find("binary_compressed\n") + 18;
    std::string bad = file;
    for (std::size_t i = body + 8; i < bad.size(); i += 3) bad[i] = char(0xff);
    expect_error(bad, "corrupt binary_compressed data");
    bad = file;
    std::uint32_t unpacked = 0;
    std::memcpy(&unpacked, bad.data() + body + 4, 4);
    unpacked += 4;
    std::memcpy(bad.data() + body + 4, &unpacked, 4);
    expect_error(bad, "binary_compressed data expands to");
    expect_error(file.substr(0, body + 5), "needs an 8-byte size header");
    expect_error(file.substr(0, file.size() - 1), "truncated: binary_compressed block of");
}

// Every prefix and a sweep of single-byte corruptions of valid files: errors, never a crash.
TEST(PcdMalformed, EveryPrefixAndFlipIsHandled) {
    const PointCloud c = sample_cloud({5e5, 5e6, 100}, true);
    for (Encoding e : kEncodings) {
        const std::string file = *io::encode_pcd(c, e);
        for (std::size_t n = 0; n < file.size(); ++n) {
            auto r = io::parse_pcd(std::string_view(file).substr(0, n), "cut.pcd");
            if (!r.ok()) {
                EXPECT_EQ(r.error().message.rfind("cut.pcd: ", 0), 0u);
            }
        }
        for (std::size_t i = 0; i < file.size(); ++i) {
            std::string bad = file;
            bad[i] = static_cast<char>(bad[i] ^ 0x5a);
            (void)io::parse_pcd(bad, "flip.pcd");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// PCL's real files

struct RealFile {
    const char* path;
    std::size_t points;
    std::uint32_t height;
};

const RealFile kRealFiles[] = {
    {"pcl-room/room_scan1.pcd", 112586, 1},
    {"pcl-room/room_scan2.pcd", 112624, 1},
    {"pcl-terrain/samp11-utm.pcd", 38010, 1},
    {"pcl-terrain/samp11-utm-ground.pcd", 21786, 1},
    {"fast_gicp-velodyne/251370668.pcd", 69088, 1},
    {"fast_gicp-velodyne/251371071.pcd", 69792, 1},
    {"pcl-kinect-static/frame_20121214T142255.814212.pcd", 307200, 480},
    {"pcl-kinect-static/frame_20121214T142256.068683.pcd", 307200, 480},
    {"pcl-kinect-static/frame_20121214T142256.332395.pcd", 307200, 480},
    {"pcl-objects/car6.pcd", 10031, 1},
    {"pcl-objects/lamppost.pcd", 1771, 1},
    {"pcl-objects/milk.pcd", 13704, 1},
};

TEST(PcdReal, ReadsPclFilesAndReencodesThemExactly) {
    const fs::path root = MAPDIFF_REAL_DATA;
    if (!fs::exists(root)) GTEST_SKIP() << "real data not found at " << root;
    for (const RealFile& f : kRealFiles) {
        SCOPED_TRACE(f.path);
        const fs::path path = root / f.path;
        if (!fs::exists(path)) GTEST_SKIP() << "missing " << path;
        const std::string bytes = test::slurp(path);
        const PointCloud c = parse_ok(bytes);
        EXPECT_EQ(c.size(), f.points);
        EXPECT_EQ(c.height, f.height);
        if (f.height > 1) {
            EXPECT_EQ(c.width, 640u);
            EXPECT_GT(count_nonfinite(c), 0u) << "Kinect frames keep their NaN pixels";
            ASSERT_NE(c.field("rgba"), nullptr);
            EXPECT_EQ(c.field("rgba")->type, ScalarType::UInt32);
            ASSERT_TRUE(c.sensor_pose) << "VIEWPOINT 0 0 0 0 1 0 0 is not identity";
        }
        EXPECT_LT(count_nonfinite(c), c.size());
        for (Encoding e : kEncodings) expect_same(c, round_trip(c, e));
    }
}

TEST(PcdReal, VelodyneHasIntensity) {
    const fs::path path = fs::path(MAPDIFF_REAL_DATA) / "fast_gicp-velodyne/251370668.pcd";
    if (!fs::exists(path)) GTEST_SKIP() << "real data not found: " << path;
    const PointCloud c = parse_ok(test::slurp(path));
    ASSERT_EQ(c.fields.size(), 1u);
    EXPECT_EQ(c.fields[0].name, "intensity");
    EXPECT_EQ(c.fields[0].type, ScalarType::Float32);
}

}  // namespace
}  // namespace mapdiff
