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

// A floor seen from above leaves x, y and yaw undetermined: `align` and `detect --align` refuse
// the pose with one line naming the weak directions, unless --allow-degenerate.
TEST(CliAlign, DegeneratePoseIsRefusedUnlessAllowed) {
    const fs::path dir = fs::temp_directory_path() / "mapdiff_cli_align_floor";
    fs::create_directories(dir);
    const auto write_floor = [&](const fs::path& file, double half, double step) {
        std::ofstream out(file);
        out << "x y z\n";
        for (double x = -half; x <= half; x += step)
            for (double y = -half; y <= half; y += step) out << x << ' ' << y << " 0\n";
    };
    write_floor(dir / "ref.xyz", 5.0, 0.05);
    write_floor(dir / "scan.xyz", 2.0, 0.043);
    const std::string pair =
        " --reference " + (dir / "ref.xyz").string() + " --scan " + (dir / "scan.xyz").string();
    const CliRun refused = run_cli("align" + pair);
    EXPECT_EQ(refused.exit_code, 1);
    EXPECT_NE(refused.out.find("degenerate true"), std::string::npos) << refused.out;
    EXPECT_NE(refused.err.find("not determined"), std::string::npos) << refused.err;
    EXPECT_NE(refused.err.find("--allow-degenerate"), std::string::npos) << refused.err;
    EXPECT_EQ(std::count(refused.err.begin(), refused.err.end(), '\n'), 1) << refused.err;
    EXPECT_EQ(run_cli("align" + pair + " --allow-degenerate").exit_code, 0);

    const fs::path out = dir / "changes.ply";
    fs::remove(out);
    const std::string detect = "detect --method c2c --align icp --output " + out.string() + pair;
    const CliRun d = run_cli(detect);
    EXPECT_EQ(d.exit_code, 1);
    EXPECT_NE(d.err.find("--align icp: the pose is not determined"), std::string::npos) << d.err;
    EXPECT_EQ(std::count(d.err.begin(), d.err.end(), '\n'), 1) << d.err;
    EXPECT_FALSE(fs::exists(out));
    const CliRun allowed = run_cli(detect + " --allow-degenerate");
    EXPECT_EQ(allowed.exit_code, 0) << allowed.err;
    EXPECT_TRUE(fs::exists(out));
}
