// Text (.xyz .txt .csv .asc .pts) and KITTI .bin readers and writers on hand-written inputs.

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <string>

#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::io {
namespace {

PointCloud parse_ok(std::string_view text, const std::string& name = "test.xyz") {
    auto r = parse_text(text, name);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? std::move(r).value() : PointCloud{};
}

std::string error_of(std::string_view text, const std::string& name = "bad.txt") {
    auto r = parse_text(text, name);
    EXPECT_FALSE(r.ok());
    return r.ok() ? std::string() : r.error().message;
}

void expect_same_cloud(const PointCloud& a, const PointCloud& b) {
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(a.origin, b.origin);
    for (std::size_t i = 0; i < a.size(); ++i)
        for (int k = 0; k < 3; ++k) {
            if (std::isnan(a.points[i][k]))
                EXPECT_TRUE(std::isnan(b.points[i][k]));
            else
                EXPECT_EQ(a.points[i][k], b.points[i][k]) << i;
        }
    ASSERT_EQ(a.fields.size(), b.fields.size());
    for (std::size_t k = 0; k < a.fields.size(); ++k) {
        EXPECT_EQ(a.fields[k].name, b.fields[k].name);
        EXPECT_EQ(a.fields[k].type, b.fields[k].type);
        EXPECT_EQ(a.fields[k].bytes, b.fields[k].bytes) << a.fields[k].name;
    }
}

PointCloud round_trip(const PointCloud& c, char sep) {
    auto text = encode_text(c, sep, 9);
    EXPECT_TRUE(text.ok());
    return parse_ok(*text, sep == ',' ? "rt.csv" : "rt.xyz");
}

TEST(Text, PlainXyz) {
    const PointCloud c = parse_ok("1 2 3\n4.5\t-5e-1  6\n\n+7 8 9\r\n");
    ASSERT_EQ(c.size(), 3u);
    EXPECT_EQ(c.origin, Eigen::Vector3d::Zero());
    EXPECT_EQ(c.points[1], Eigen::Vector3f(4.5f, -0.5f, 6.0f));
    EXPECT_EQ(c.points[2], Eigen::Vector3f(7, 8, 9));
    EXPECT_TRUE(c.fields.empty());
}

TEST(Text, ExtraColumnsWithoutHeaderAreNumbered) {
    const PointCloud c = parse_ok("1 2 3 0.25 7\n4 5 6 0.5 8\n");
    ASSERT_EQ(c.fields.size(), 2u);
    EXPECT_EQ(c.fields[0].name, "field_3");
    EXPECT_EQ(c.fields[1].name, "field_4");
    EXPECT_EQ(c.fields[0].type, ScalarType::Float32);
    EXPECT_EQ(c.fields[1].get(1), 8.0);
}

TEST(Text, CsvHeaderWithSpacesAroundCommas) {
    // libpointmatcher style.
    const PointCloud c =
        parse_ok("x,y,z,nx,ny,nz\n-3.5376 , 0.639553 , -1.37678 , -0.06,0.17,0.98\n", "car.csv");
    ASSERT_EQ(c.size(), 1u);
    EXPECT_EQ(c.points[0], Eigen::Vector3f(-3.5376f, 0.639553f, -1.37678f));
    ASSERT_NE(c.field("nz"), nullptr);
    EXPECT_EQ(c.field("nz")->as<float>()[0], 0.98f);
}

TEST(Text, QuotedHeaderAnyCaseAndColumnOrder) {
    const PointCloud c = parse_ok(
        "\"Intensity\",\"X\",\"Y\",\"Z\",\"M3C2 distance\"\n10,194506.86,259235.01,426.54,1.5\n"
        "11,194503.85,259234.26,426.57,-2\n",
        "m3c2.txt");
    ASSERT_EQ(c.size(), 2u);
    ASSERT_NE(c.field("Intensity"), nullptr);
    ASSERT_NE(c.field("M3C2_distance"), nullptr);
    EXPECT_EQ(c.field("M3C2_distance")->get(1), -2.0);
    // Large coordinates are re-based; the world value keeps its decimals.
    EXPECT_NE(c.origin.x(), 0.0);
    EXPECT_EQ(c.origin.z(), 0.0);
    EXPECT_NEAR(c.world(0).x(), 194506.86, 1e-6);
    EXPECT_NEAR(c.world(1).y(), 259234.26, 1e-6);
    EXPECT_EQ(c.points[1].z(), 426.57f);
}

TEST(Text, CloudCompareAndCommentHeaders) {
    const PointCloud a = parse_ok("//X Y Z C2C_absolute_distances\n1 2 3 0.5\n");
    ASSERT_NE(a.field("C2C_absolute_distances"), nullptr);
    const PointCloud b = parse_ok("# produced by a tool\n# x y z intensity\n1;2;3;4\n5;6;7;8\n");
    ASSERT_EQ(b.size(), 2u);
    ASSERT_NE(b.field("intensity"), nullptr);
    EXPECT_EQ(b.field("intensity")->get(1), 8.0);
    const PointCloud c = parse_ok("#just a comment\n1 2 3\n# another\n4 5 6\n");
    EXPECT_EQ(c.size(), 2u);
    EXPECT_TRUE(c.fields.empty());
}

TEST(Text, SemicolonAndTabs) {
    const PointCloud c = parse_ok("x;y;z;a\n1;2;3;4\n");
    EXPECT_EQ(c.field("a")->get(0), 4.0);
    const PointCloud t = parse_ok("1\t2\t3\n");
    EXPECT_EQ(t.points[0], Eigen::Vector3f(1, 2, 3));
}

TEST(Text, PtsCountLine) {
    const PointCloud c = parse_ok("2\n1 2 3 -100 255 0 10\n4 5 6 200 1 2 3\n", "scan.pts");
    ASSERT_EQ(c.size(), 2u);
    EXPECT_EQ(c.field("intensity")->get(0), -100.0);
    EXPECT_EQ(c.field("blue")->get(1), 3.0);
    EXPECT_NE(error_of("3\n1 2 3\n", "scan.pts").find("count line says 3 points, found 1"),
              std::string::npos);
}

TEST(Text, NanTokens) {
    const PointCloud c = parse_ok("x y z v\nnan NaN 1 -nan\n1 2 3 4\n");
    ASSERT_EQ(c.size(), 2u);
    EXPECT_TRUE(std::isnan(c.points[0].x()));
    EXPECT_TRUE(std::isnan(c.points[0].y()));
    EXPECT_TRUE(std::isnan(c.field("v")->get(0)));
    expect_same_cloud(c, round_trip(c, ' '));
}

TEST(Text, Errors) {
    std::string e = error_of("1 2 3\n4 5\n");
    EXPECT_EQ(e, "bad.txt: line 2: expected 3 columns, found 2");
    e = error_of("x y z\n1 2 3\n\n4 5 abc\n");
    EXPECT_EQ(e, "bad.txt: line 4: 'abc' is not a number");
    EXPECT_EQ(error_of(""), "bad.txt: empty file");
    EXPECT_EQ(error_of("\n\n# only a comment\n"), "bad.txt: no points and no header");
    EXPECT_NE(error_of("1 2\n3 4\n").find("need at least 3 columns"), std::string::npos);
    EXPECT_NE(error_of(std::string("1 2 3\n\0\x01\x02", 9)).find("binary data"), std::string::npos);
    EXPECT_NE(error_of("x,y\n1,2\n").find("fewer than 3"), std::string::npos);
    EXPECT_NE(error_of("1,2,,3\n").find("line 1: '' is not a number"), std::string::npos);
}

TEST(Text, HeaderOnlyIsAnEmptyCloud) {
    const PointCloud c = parse_ok("x y z score\n");
    EXPECT_EQ(c.size(), 0u);
    ASSERT_NE(c.field("score"), nullptr);
}

TEST(Text, RoundTripIsExact) {
    PointCloud c;
    c.resize(300);
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(-100, 100);
    c.add_field("change", ScalarType::UInt8);
    c.add_field("score", ScalarType::Float32);
    for (std::size_t i = 0; i < c.size(); ++i) {
        c.points[i] = Eigen::Vector3f(u(rng), u(rng), u(rng) * 1e-3f);
        c.field("change")->set(i, static_cast<double>(i % 2));
        c.field("score")->as<float>()[i] = u(rng) / 7.0f;
    }
    // parse(encode(c)) has float32 fields; from then on every round trip is exact.
    for (char sep : {' ', ','}) {
        const PointCloud first = round_trip(c, sep);
        ASSERT_EQ(first.size(), c.size());
        for (std::size_t i = 0; i < c.size(); ++i) {
            EXPECT_EQ(first.points[i], c.points[i]);
            EXPECT_EQ(first.field("change")->get(i), c.field("change")->get(i));
            EXPECT_EQ(first.field("score")->get(i), c.field("score")->get(i));
        }
        expect_same_cloud(first, round_trip(first, sep));
    }
}

TEST(Text, LargeCoordinatesRoundTripExactly) {
    std::string text = "x y z\n";
    std::mt19937 rng(5);
    std::uniform_int_distribution<int> mm(0, 999999);
    for (int i = 0; i < 200; ++i)
        text += std::to_string(637000 + mm(rng) / 1000) + "." + std::to_string(mm(rng) % 1000) +
                " " + std::to_string(5e6 + mm(rng) * 1e-3) + " " + std::to_string(mm(rng) * 1e-4) +
                "\n";
    const PointCloud c = parse_ok(text);
    EXPECT_GT(c.origin.x(), 6e5);
    EXPECT_GT(c.origin.y(), 4e6);
    EXPECT_EQ(c.origin.z(), 0.0);
    expect_same_cloud(c, round_trip(c, ' '));
    expect_same_cloud(c, round_trip(c, ','));
    // The world coordinates keep their millimetres.
    std::size_t line_start = text.find('\n') + 1;
    const double x0 = std::stod(text.substr(line_start));
    EXPECT_NEAR(c.world(0).x(), x0, 1e-4);
}

TEST(Text, WriterHeaderAndSeparator) {
    PointCloud c;
    c.resize(1);
    c.points[0] = Eigen::Vector3f(0.1f, 2, -3);
    c.add_field("my field", ScalarType::Int16).set(0, -7);
    auto csv = encode_text(c, ',', 9);
    ASSERT_TRUE(csv.ok());
    EXPECT_EQ(*csv, "x,y,z,my_field\n0.1,2,-3,-7\n");
    auto xyz = encode_text(c, ' ', 3);
    ASSERT_TRUE(xyz.ok());
    EXPECT_EQ(*xyz, "x y z my_field\n0.1 2 -3 -7\n");
}

TEST(Kitti, ReadWrite) {
    float rec[8] = {1.5f, -2, 3, 0.25f, 4, 5, 6, 0.75f};
    std::string bytes(reinterpret_cast<const char*>(rec), sizeof(rec));
    auto c = parse_kitti_bin(bytes, "000000.bin");
    ASSERT_TRUE(c.ok());
    ASSERT_EQ(c->size(), 2u);
    EXPECT_EQ(c->points[0], Eigen::Vector3f(1.5f, -2, 3));
    EXPECT_EQ(c->field("intensity")->get(1), 0.75);
    auto back = encode_kitti_bin(*c);
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, bytes);

    PointCloud no_intensity;
    no_intensity.resize(1);
    auto zero = encode_kitti_bin(no_intensity);
    ASSERT_TRUE(zero.ok());
    EXPECT_EQ(*zero, std::string(16, '\0'));
}

TEST(Kitti, Errors) {
    auto bad = parse_kitti_bin(std::string(17, '\0'), "x.bin");
    ASSERT_FALSE(bad.ok());
    EXPECT_EQ(bad.error().message.rfind("x.bin: size 17 bytes is not a multiple of 16", 0), 0u);
    auto empty = parse_kitti_bin("", "x.bin");
    ASSERT_FALSE(empty.ok());
    EXPECT_EQ(empty.error().message, "x.bin: empty file");
}

TEST(Text, GarbageNeverCrashes) {
    std::mt19937 rng(9);
    const std::string alphabet = "0123456789.,; \t\n#/-+eEnaNxyz\"";
    for (int trial = 0; trial < 3000; ++trial) {
        std::string s(rng() % 200, ' ');
        for (char& ch : s) ch = alphabet[rng() % alphabet.size()];
        auto r = parse_text(s, "fuzz.txt");
        if (r.ok()) {
            EXPECT_TRUE(check_consistency(*r).empty());
        } else {
            EXPECT_EQ(r.error().message.rfind("fuzz.txt: ", 0), 0u);
            EXPECT_EQ(r.error().message.find('\n'), std::string::npos);
        }
    }
}

}  // namespace
}  // namespace mapdiff::io
