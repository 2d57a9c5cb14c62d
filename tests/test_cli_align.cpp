// `mapdiff align` and `detect --align` on the built CLI: the pose, JSON, and one-line errors.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_test_util.hpp"

namespace fs = std::filesystem;

namespace {

using mapdiff::test::CliRun;

CliRun run_cli(const std::string& args) {
    return mapdiff::test::run_cli(args,
                                  std::filesystem::temp_directory_path() / "mapdiff_cli_align");
}

const std::string kVel = std::string(MAPDIFF_REAL_DATA) + "/fast_gicp-velodyne/";

}  // namespace

TEST(CliAlign, PrintsPoseAndJson) {
    if (!fs::exists(kVel + "relative.txt")) GTEST_SKIP() << "no velodyne data";
    const std::string args =
        "align --reference " + kVel + "251370668.pcd --scan " + kVel + "251371071.pcd";
    const CliRun text = run_cli(args);
    ASSERT_EQ(text.exit_code, 0) << text.err;
    EXPECT_NE(text.out.find("converged true"), std::string::npos) << text.out;
    const CliRun json = run_cli(args + " --method ndt --json");
    ASSERT_EQ(json.exit_code, 0) << json.err;
    const auto j = nlohmann::json::parse(json.out);
    EXPECT_TRUE(j["converged"].get<bool>());
    EXPECT_NEAR(j["pose_xyz_quat"][0].get<double>(), 0.4857, 0.03);  // relative.txt x
    EXPECT_NEAR(j["pose_xyz_quat"][1].get<double>(), 0.1064, 0.03);
}

TEST(CliAlign, BadInputAndNoConvergenceGiveOneLine) {
    const CliRun missing = run_cli("align --reference /nonexistent.pcd --scan /nonexistent.pcd");
    EXPECT_EQ(missing.exit_code, 1);
    EXPECT_EQ(std::count(missing.err.begin(), missing.err.end(), '\n'), 1) << missing.err;
    if (!fs::exists(kVel + "relative.txt")) GTEST_SKIP() << "no velodyne data";
    const std::string args = "align --reference " + kVel + "251370668.pcd --scan " + kVel +
                             "251371071.pcd --initial '500 0 0 0 0 0 1'";
    const CliRun far = run_cli(args);
    EXPECT_EQ(far.exit_code, 1);
    EXPECT_NE(far.err.find("did not converge"), std::string::npos) << far.err;
    EXPECT_EQ(std::count(far.err.begin(), far.err.end(), '\n'), 1) << far.err;
    EXPECT_EQ(run_cli(args + " --allow-unconverged").exit_code, 0);
    EXPECT_EQ(run_cli(args + " --set nonsense=1").exit_code, 1);
}
