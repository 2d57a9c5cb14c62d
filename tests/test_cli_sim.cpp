// `mapdiff simulate` on the built binary: the files of DESIGN.md, read back and compared with the
// library's own simulation for the same seed (a round trip through the files), and one error
// line for bad input.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_test_util.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/sim/scenario.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;

namespace {

using test::slurp;

struct CliResult {
    int code = -1;
    std::string err;
};

CliResult run_cli(const std::string& args, const fs::path& dir) {
    const test::CliRun r = test::run_cli(args, dir);
    return {r.exit_code, r.err};
}

class SimulateCli : public ::testing::Test {
  protected:
    void SetUp() override { dir_ = test::fresh_test_dir("mapdiff_sim_"); }
    void TearDown() override { fs::remove_all(dir_); }
    fs::path dir_;
};

std::vector<std::uint8_t> field_bytes(const PointCloud& c, const char* name) {
    const Field* f = c.field(name);
    if (!f) return {};
    std::vector<std::uint8_t> out(f->size());
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<std::uint8_t>(f->get(i) != 0);
    return out;
}

}  // namespace

TEST_F(SimulateCli, FilesRoundTripToTheLibrarySimulation) {
    const fs::path out = dir_ / "office";
    const CliResult r = run_cli("simulate --scenario office --seed 4 --output " + out.string() +
                                    " --set sweep_period_s=0.5 --set localisation_sigma_m=0.1",
                                dir_);
    ASSERT_EQ(r.code, 0) << r.err;
    auto sim = sim::simulate_scenario(
        "office", 4, {{"sweep_period_s", "0.5"}, {"localisation_sigma_m", "0.1"}}, {});
    ASSERT_TRUE(sim.ok());

    auto ref = io::read_cloud(out / "reference.ply");
    ASSERT_TRUE(ref.ok()) << ref.error().message;
    EXPECT_EQ(ref->points, sim->reference.points);
    EXPECT_EQ(field_bytes(*ref, "change"), sim::change_labels(sim->reference));
    ASSERT_NE(ref->field("object_id"), nullptr);
    EXPECT_EQ(ref->field("object_id")->type, ScalarType::Int32);
    ASSERT_EQ(ref->field("change")->type, ScalarType::UInt8);

    ASSERT_EQ(sim->scans.size(), 3u);
    std::istringstream poses(slurp(out / "poses.txt")), truth_poses(slurp(out / "poses_true.txt"));
    for (std::size_t i = 0; i < 3; ++i) {
        char name[32];
        std::snprintf(name, sizeof name, "%06zu.ply", i);
        auto scan = io::read_cloud(out / "scans" / name);
        ASSERT_TRUE(scan.ok()) << scan.error().message;
        EXPECT_EQ(scan->points, sim->scans[i].cloud.points);
        EXPECT_EQ(field_bytes(*scan, "change"), sim::change_labels(sim->scans[i].cloud));
        double t, x, y, z, qx, qy, qz, qw;
        ASSERT_TRUE(poses >> t >> x >> y >> z >> qx >> qy >> qz >> qw);
        EXPECT_NEAR(x, sim->scans[i].estimated_pose.translation().x(), 1e-8);
        const Eigen::Quaterniond q(sim->scans[i].estimated_pose.linear());
        EXPECT_NEAR(std::abs(q.dot(Eigen::Quaterniond(qw, qx, qy, qz))), 1.0, 1e-9);
        ASSERT_TRUE(truth_poses >> t >> x >> y >> z >> qx >> qy >> qz >> qw);
        EXPECT_NEAR(y, sim->scans[i].true_pose.translation().y(), 1e-8);
    }
    const auto truth = nlohmann::json::parse(slurp(out / "truth.json"));
    EXPECT_EQ(truth["scenario"], "office");
    EXPECT_EQ(truth["seed"], 4);
    EXPECT_EQ(truth["parameters"]["sweep_period_s"], "0.5");
    ASSERT_EQ(truth["objects"].size(), 3u);
    EXPECT_EQ(truth["objects"][0]["kind"], "appeared");
    EXPECT_EQ(truth["objects"][0]["shape"], "person");
    EXPECT_TRUE(truth["objects"][0]["reference_box"].is_null());
    EXPECT_EQ(truth["objects"][1]["scans"], nlohmann::json::array({1}));
    EXPECT_EQ(truth["scans"][2]["points"], sim->scans[2].cloud.size());
}

TEST_F(SimulateCli, BadScenarioOrParameterIsOneErrorLine) {
    for (const std::string& args :
         {"simulate --scenario moon --output " + (dir_ / "a").string(),
          "simulate --scenario hall --set nope=1 --output " + (dir_ / "b").string(),
          "simulate --scenario hall --set frames=many --output " + (dir_ / "c").string()}) {
        const CliResult r = run_cli(args, dir_);
        EXPECT_EQ(r.code, 1) << args;
        EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    }
    EXPECT_FALSE(fs::exists(dir_ / "a"));
    EXPECT_FALSE(fs::exists(dir_ / "b" / "truth.json"));
}
