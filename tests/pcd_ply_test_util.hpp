#pragma once
// Shared by test_io_pcd.cpp and test_io_ply.cpp: a cloud that exercises every corner of a
// faithful round trip, and the comparison that defines "exact".

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff::test {

inline std::string slurp(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

template <class T>
void fill(PointCloud& c, const std::string& name, const std::vector<T>& values) {
    Field& f = c.add_field(name, scalar_type_of<T>());
    for (std::size_t i = 0; i < values.size(); ++i)
        std::memcpy(&f.as<T>()[i], &values[i], sizeof(T));
}

// 4 x 3 organized, NaN points kept in place, a sensor pose, awkward values in every type.
// `wide` adds 64-bit integer fields (PCD can store them, PLY cannot).
inline PointCloud sample_cloud(const Eigen::Vector3d& origin, bool wide) {
    constexpr float nan = std::numeric_limits<float>::quiet_NaN();
    PointCloud c;
    c.origin = origin;
    c.points = {{0.1f, -0.2f, 0.3f},
                {1e-7f, 123.456f, -98.765f},
                {nan, nan, nan},
                {1.f / 3, 2.f / 3, 1e-3f},
                {-0.f, 0.f, 42.f},
                {7.25f, -7.25f, 0.5f},
                {nan, 1.f, 2.f},
                {3.f, 4.f, 5.f},
                {99.999f, -99.999f, 1e-30f},
                {0.f, 0.f, 0.f},
                {-1.5f, 2.5f, -3.5f},
                {12.f, 13.f, 14.f}};
    c.width = 4;
    c.height = 3;
    fill<float>(c, "intensity",
                {0.f, 1.f, nan, -0.f, 1e-40f, 3.4e38f, -2.f, 0.1f, 0.2f, 0.3f,
                 std::numeric_limits<float>::infinity(), 5.f});
    fill<std::uint8_t>(c, "label", {0, 1, 2, 3, 255, 128, 7, 8, 9, 10, 11, 12});
    fill<std::uint16_t>(c, "ring", {0, 65535, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11});
    fill<std::int32_t>(c, "id", {-2147483647 - 1, 2147483647, -1, 0, 1, 2, 3, 4, 5, 6, 7, 8});
    fill<double>(c, "time",
                 {1e9 + 0.123456789, -1.0, 0.1, 2.0 / 3, 1e-300, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0,
                  std::numeric_limits<double>::quiet_NaN()});
    fill<std::int8_t>(c, "i8", {-128, 127, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
    fill<std::int16_t>(c, "i16", {-32768, 32767, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
    fill<std::uint32_t>(c, "u32", {0, 4294967295u, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10});
    // Packed colour whose alpha 0xff makes the float a NaN with a payload.
    std::vector<float> rgb(12);
    for (std::size_t i = 0; i < rgb.size(); ++i) {
        const std::uint32_t bits = 0xff000000u | static_cast<std::uint32_t>(i * 0x010203);
        std::memcpy(&rgb[i], &bits, 4);
    }
    fill<float>(c, "rgb", rgb);
    if (wide) {
        fill<std::int64_t>(c, "i64",
                           {std::numeric_limits<std::int64_t>::min(), -1, 0, 1, 2, 3, 4, 5, 6, 7, 8,
                            std::numeric_limits<std::int64_t>::max()});
        fill<std::uint64_t>(
            c, "u64",
            {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, std::numeric_limits<std::uint64_t>::max()});
    }
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::AngleAxisd(0.6931, Eigen::Vector3d(0.2, 0.3, 1).normalized()).matrix();
    pose.translation() = origin + Eigen::Vector3d(1.79387, 0.720047, -0.5);
    c.sensor_pose = pose;
    return c;
}

// Exact: same shape, same field names, types and bytes, world coordinates to 1e-6 m, and with a
// zero origin the same point bits. (With a nonzero origin the file holds origin + point in
// double, and a tiny point such as 1e-7 next to 5e6 does not survive that sum bit for bit.)
inline void expect_same(const PointCloud& a, const PointCloud& b) {
    ASSERT_EQ(a.size(), b.size());
    EXPECT_EQ(a.width, b.width);
    EXPECT_EQ(a.height, b.height);
    EXPECT_EQ(a.origin, b.origin);
    ASSERT_EQ(a.fields.size(), b.fields.size());
    for (std::size_t j = 0; j < a.fields.size(); ++j) {
        EXPECT_EQ(a.fields[j].name, b.fields[j].name);
        EXPECT_EQ(a.fields[j].type, b.fields[j].type) << a.fields[j].name;
        EXPECT_TRUE(a.fields[j].bytes == b.fields[j].bytes) << "field " << a.fields[j].name;
    }
    if (a.origin == Eigen::Vector3d::Zero()) {
        EXPECT_EQ(0, std::memcmp(a.points.data(), b.points.data(), a.size() * sizeof(a.points[0])))
            << "point bits differ";
    }
    for (std::size_t i = 0; i < a.size(); ++i) {
        const Eigen::Vector3d wa = a.world(i), wb = b.world(i);
        for (int k = 0; k < 3; ++k) {
            if (std::isnan(wa[k])) {
                EXPECT_TRUE(std::isnan(wb[k])) << "point " << i;
            } else {
                EXPECT_NEAR(wa[k], wb[k], 1e-6) << "point " << i << " axis " << k;
            }
        }
    }
    ASSERT_EQ(a.sensor_pose.has_value(), b.sensor_pose.has_value());
    if (a.sensor_pose) {
        EXPECT_TRUE(a.sensor_pose->matrix().isApprox(b.sensor_pose->matrix(), 1e-12));
    }
}

}  // namespace mapdiff::test
