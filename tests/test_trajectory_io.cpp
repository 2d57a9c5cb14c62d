// TUM and KITTI trajectory files: hand-written lines with known poses, format detection by
// column count, and one error naming file and line for each kind of bad input.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "mapdiff/io/trajectory_io.hpp"

using namespace mapdiff;

TEST(Trajectory, ReadsTumWithComments) {
    const std::string text =
        "# timestamp tx ty tz qx qy qz qw\n"
        "1305031102.1758 1.0 2.0 3.0 0 0 0 1\n"
        "\n"
        "  # indented comment\n"
        "1305031102.2 -1 0.5 +2e-1 0 0 0.7071067811865476 0.7071067811865476\r\n";
    auto poses = io::parse_trajectory(text, "traj.txt");
    ASSERT_TRUE(poses.ok()) << poses.error().message;
    ASSERT_EQ(poses->size(), 2u);
    EXPECT_DOUBLE_EQ((*poses)[0].time, 1305031102.1758);
    EXPECT_TRUE((*poses)[0].pose.translation().isApprox(Eigen::Vector3d(1, 2, 3)));
    EXPECT_TRUE((*poses)[0].pose.linear().isIdentity(1e-12));
    EXPECT_TRUE((*poses)[1].pose.translation().isApprox(Eigen::Vector3d(-1, 0.5, 0.2)));
    // 90 degrees about z takes x to y.
    EXPECT_TRUE(((*poses)[1].pose.linear() * Eigen::Vector3d::UnitX())
                    .isApprox(Eigen::Vector3d::UnitY(), 1e-12));
}

TEST(Trajectory, ReadsKittiRowMajor) {
    // Rotation 90 degrees about z, translation (4, 5, 6); then the identity at the origin.
    const std::string text = "0 -1 0 4 1 0 0 5 0 0 1 6\n1 0 0 0 0 1 0 0 0 0 1 0";
    auto poses = io::parse_trajectory(text, "00.txt");
    ASSERT_TRUE(poses.ok()) << poses.error().message;
    ASSERT_EQ(poses->size(), 2u);
    EXPECT_DOUBLE_EQ((*poses)[0].time, 0.0);
    EXPECT_DOUBLE_EQ((*poses)[1].time, 1.0);
    EXPECT_TRUE((*poses)[0].pose.translation().isApprox(Eigen::Vector3d(4, 5, 6)));
    EXPECT_TRUE(((*poses)[0].pose * Eigen::Vector3d(1, 0, 0)).isApprox(Eigen::Vector3d(4, 6, 6)));
    EXPECT_TRUE((*poses)[1].pose.matrix().isIdentity(1e-12));
}

TEST(Trajectory, ErrorsNameFileAndLine) {
    const auto error = [](const std::string& text) {
        auto r = io::parse_trajectory(text, "p.txt");
        return r.ok() ? std::string("ok") : r.error().message;
    };
    EXPECT_EQ(error("1 2 3\n"),
              "p.txt:1: expected 8 numbers (TUM: t x y z qx qy qz qw) or 12 "
              "(KITTI: 3x4 matrix), got 3");
    EXPECT_EQ(error("#c\n0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n"),
              "p.txt:3: expected 8 numbers like the first pose line, got 7");
    EXPECT_EQ(error("0 0 0 0 0 0 0 1\n1 0 0 x 0 0 0 1\n"), "p.txt:2: not a list of finite numbers");
    EXPECT_EQ(error("0 0 0 nan 0 0 0 1\n"), "p.txt:1: not a list of finite numbers");
    EXPECT_NE(error("0 0 0 0 0 0 0 2\n").find("p.txt:1: quaternion is not unit length"),
              std::string::npos);
    EXPECT_EQ(error("2 0 0 0 0 1 0 0 0 0 1 0\n"),
              "p.txt:1: the 3x3 rotation block is not a rotation");
    EXPECT_EQ(error("-1 0 0 0 0 1 0 0 0 0 1 0\n"),
              "p.txt:1: the 3x3 rotation block is not a rotation");  // a reflection
    EXPECT_EQ(error("# only a comment\n\n"), "p.txt: no poses in the file");
    EXPECT_EQ(error(""), "p.txt: no poses in the file");
}

TEST(Trajectory, ReadsFileAndNamesMissingOne) {
    const auto dir = std::filesystem::temp_directory_path() / "mapdiff_trajectory_test";
    std::filesystem::create_directories(dir);
    const auto path = dir / "poses.txt";
    std::ofstream(path) << "0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n";
    auto poses = io::read_trajectory(path);
    ASSERT_TRUE(poses.ok()) << poses.error().message;
    EXPECT_EQ(poses->size(), 2u);
    auto missing = io::read_trajectory(dir / "absent.txt");
    ASSERT_FALSE(missing.ok());
    EXPECT_NE(missing.error().message.find("absent.txt"), std::string::npos);
    std::filesystem::remove_all(dir);
}
