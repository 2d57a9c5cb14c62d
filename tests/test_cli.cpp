// The CLI contract of DESIGN.md, exercised on the built binary: outputs keep every point in
// order, bad input gives one error line naming the file, a non-zero exit and no output file.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_test_util.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/sim/demo_scene.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;

namespace {

using test::CliRun;
using test::slurp;

class Cli : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() /
               ("mapdiff_cli_" +
                std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
        fs::remove_all(dir_);
        fs::create_directories(dir_);
    }
    void TearDown() override { fs::remove_all(dir_); }

    CliRun run(const std::string& args) { return test::run_cli(args, dir_); }
    std::string path(const std::string& name) const { return (dir_ / name).string(); }

    // A small reference/scan pair from the demo scene, written as PLY.
    void write_pair() {
        sim::DemoSceneConfig config;
        config.points_per_m2 = 60;
        const sim::DemoScene scene = sim::make_demo_scene(config);
        PointCloud scan = scene.scan;
        Field& truth = scan.add_field("truth", ScalarType::UInt8);
        for (std::size_t i = 0; i < scan.size(); ++i) truth.set(i, scene.scan_truth[i]);
        ASSERT_TRUE(io::write_cloud(path("ref.ply"), scene.reference).ok());
        ASSERT_TRUE(io::write_cloud(path("scan.ply"), scan).ok());
        scan_size_ = scan.size();
    }

    fs::path dir_;
    std::size_t scan_size_ = 0;
};

int lines(const std::string& s) {
    return static_cast<int>(std::count(s.begin(), s.end(), '\n'));
}

}  // namespace

TEST_F(Cli, MethodsListsTheBaselinesWithDefaults) {
    const CliRun r = run("methods --json");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    std::vector<std::string> names;
    for (const auto& m : j) names.push_back(m["name"]);
    for (const char* want : {"c2c", "xor", "xor-overlap"})
        EXPECT_NE(std::find(names.begin(), names.end(), want), names.end()) << want;
    EXPECT_EQ(j[0]["parameters"][0]["unit"], "m");
}

TEST_F(Cli, DetectKeepsEveryPointInOrderAndReports) {
    write_pair();
    const CliRun r =
        run("detect --method c2c --reference " + path("ref.ply") + " --scan " + path("scan.ply") +
            " --output " + path("out.ply") + " --removed " + path("removed.ply") + " --report " +
            path("report.json") + " --set threshold_m=0.15");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto out = io::read_cloud(path("out.ply"));
    auto scan = io::read_cloud(path("scan.ply"));
    ASSERT_TRUE(out.ok() && scan.ok());
    ASSERT_EQ(out->size(), scan_size_);
    EXPECT_EQ(out->points, scan->points);
    ASSERT_NE(out->field("truth"), nullptr);  // the input's own fields survive
    ASSERT_EQ(out->field("change")->type, ScalarType::UInt8);
    ASSERT_EQ(out->field("score")->type, ScalarType::Float32);
    std::size_t hits = 0, truth = 0;
    for (std::size_t i = 0; i < out->size(); ++i) {
        hits += out->field("change")->get(i) && out->field("truth")->get(i);
        truth += out->field("truth")->get(i) != 0;
    }
    EXPECT_GT(hits, truth / 2);
    auto removed = io::read_cloud(path("removed.ply"));
    ASSERT_TRUE(removed.ok());
    EXPECT_NE(removed->field("observed"), nullptr);
    const auto report = nlohmann::json::parse(slurp(path("report.json")));
    EXPECT_EQ(report["method"], "c2c");
    EXPECT_EQ(report["parameters"]["threshold_m"], 0.15);
    EXPECT_EQ(report["scan_points"], scan_size_);
    EXPECT_TRUE(report["timings_ms"].contains("build"));
}

TEST_F(Cli, EvalPrintsTheMetrics) {
    write_pair();
    ASSERT_EQ(run("detect --method xor --reference " + path("ref.ply") + " --scan " +
                  path("scan.ply") + " --output " + path("out.ply"))
                  .exit_code,
              0);
    const CliRun r = run("eval --prediction " + path("out.ply") + " --truth " + path("out.ply") +
                         " --truth-field truth");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    for (const char* key : {"kappa", "precision", "recall", "f1", "iou", "accuracy", "sa", "da",
                            "aa", "tp", "fp", "fn", "tn"})
        EXPECT_TRUE(j.contains(key)) << key;
    EXPECT_EQ(j["tp"].get<std::uint64_t>() + j["fp"].get<std::uint64_t>() +
                  j["fn"].get<std::uint64_t>() + j["tn"].get<std::uint64_t>(),
              scan_size_);
}

TEST_F(Cli, InfoDescribesAFile) {
    write_pair();
    const CliRun r = run("info --json " + path("scan.ply"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(r.out);
    EXPECT_EQ(j["points"], scan_size_);
    EXPECT_EQ(j["format"], "ply");
}

TEST_F(Cli, DemoRuns) {
    const CliRun r = run("demo --method c2c");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("box (added)"), std::string::npos);
    EXPECT_NE(r.out.find("kappa"), std::string::npos);
}

// occupancy needs each beam's sensor, which the sampled room has not: the demo runs it on the
// simulated office, and writes that scene (truth in `change`) beside the method's outputs.
TEST_F(Cli, DemoRunsRayCastingMethodsOnTheOffice) {
    const CliRun r = run("demo --method c2c,occupancy --output " + path("demo"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_NE(r.out.find("c2c:"), std::string::npos);
    EXPECT_NE(r.out.find("simulated office"), std::string::npos);
    EXPECT_NE(r.out.find("person (appeared)"), std::string::npos);
    for (const char* f : {"scan.ply", "c2c_scan.ply", "office_reference.ply", "office_scan_0.ply",
                          "occupancy_office_0_scan.ply", "occupancy_office_2_removed.ply"})
        EXPECT_TRUE(fs::exists(dir_ / "demo" / f)) << f;
    // The office scan as written and the method's output on it: the same points, in order.
    auto scan = io::read_cloud(path("demo/office_scan_0.ply"));
    auto out = io::read_cloud(path("demo/occupancy_office_0_scan.ply"));
    ASSERT_TRUE(scan.ok() && out.ok());
    EXPECT_EQ(out->points, scan->points);
    EXPECT_EQ(out->origin, scan->origin);
    EXPECT_NE(out->field("score"), nullptr);
}

TEST_F(Cli, DemoWithAnUnknownMethodWritesNothing) {
    const CliRun r = run("demo --method c2c,nope --output " + path("demo"));
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("unknown method 'nope'"), std::string::npos) << r.err;
    EXPECT_EQ(r.out.find("c2c:"), std::string::npos) << r.out;  // nothing ran
    EXPECT_FALSE(fs::exists(dir_ / "demo"));
}

// Each bad input: exit != 0, exactly one line on stderr containing `must_name`, no output file.
struct BadCase {
    std::string args;
    std::string must_name;
};

TEST_F(Cli, BadInputGivesOneLineAndNoOutput) {
    write_pair();
    {
        std::ofstream truncated(path("trunc.ply"), std::ios::binary);
        const std::string whole = slurp(path("scan.ply"));
        truncated << whole.substr(0, whole.size() / 2);
    }
    std::ofstream(path("empty.pcd")).close();
    std::ofstream(path("garbage.las"), std::ios::binary) << std::string(300, '\x7f');
    const std::string ref = " --reference " + path("ref.ply");
    const std::string out = " --output " + path("out.ply");
    const std::vector<BadCase> cases{
        {"detect --method c2c" + ref + " --scan " + path("missing.ply") + out, "missing.ply"},
        {"detect --method c2c" + ref + " --scan " + path("trunc.ply") + out, "trunc.ply"},
        {"detect --method c2c" + ref + " --scan " + path("empty.pcd") + out, "empty.pcd"},
        {"detect --method c2c" + ref + " --scan " + path("garbage.las") + out, "garbage.las"},
        {"detect --method nope" + ref + " --scan " + path("scan.ply") + out, "nope"},
        {"detect --method c2c --set bogus_m=1" + ref + " --scan " + path("scan.ply") + out,
         "bogus_m"},
        {"detect --method c2c --set threshold_m=x" + ref + " --scan " + path("scan.ply") + out,
         "threshold_m"},
        {"detect --method c2c --frobnicate" + ref + " --scan " + path("scan.ply") + out,
         "frobnicate"},
        {"detect --method c2c --scan-pose '1 2 3'" + ref + " --scan " + path("scan.ply") + out,
         "pose"},
        {"detect --method c2c" + ref + " --scan " + path("scan.ply") + " --output " +
             path("scan.unknownext"),
         "unknownext"},
        {"info " + path("missing.pcd"), "missing.pcd"},
        {"eval --prediction " + path("scan.ply") + " --truth " + path("ref.ply"), "scan.ply"},
    };
    for (const auto& c : cases) {
        const CliRun r = run(c.args);
        EXPECT_NE(r.exit_code, 0) << c.args;
        EXPECT_EQ(lines(r.err), 1) << c.args << "\n" << r.err;
        EXPECT_NE(r.err.find(c.must_name), std::string::npos) << c.args << "\n" << r.err;
        EXPECT_FALSE(fs::exists(path("out.ply"))) << c.args;
        EXPECT_FALSE(fs::exists(path("scan.unknownext"))) << c.args;
    }
    // Nothing half-written is left behind either (temporary names are removed).
    for (const auto& entry : fs::directory_iterator(dir_))
        EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos) << entry.path();
}

// m3c2 on the real two-epoch pair at given core points: one output point per core, with the
// M3C2 fields; --removed is an error (m3c2 has no reference side) and writes nothing.
TEST_F(Cli, M3C2AtCorePointsAndNoRemovedSide) {
    const std::string dir = std::string(MAPDIFF_REAL_DATA) + "/pdal-autzen/";
    if (!fs::exists(dir + "autzen-bmx-2010.las")) GTEST_SKIP() << "real data absent: " << dir;
    const std::string args = "detect --method m3c2 --reference " + dir + "autzen-bmx-2010.las" +
                             " --scan " + dir + "autzen-bmx-2023.las --cores " + dir +
                             "autzen-bmx-largersample.txt --set normal_radius_m=1.390432" +
                             " --set cylinder_radius_m=2.890432 --set cylinder_half_length_m=5.5";
    const CliRun r = run(args + " --output " + path("cores.ply"));
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto out = io::read_cloud(path("cores.ply"));
    ASSERT_TRUE(out.ok());
    EXPECT_EQ(out->size(), 103u);
    for (const char* name : {"change", "score", "m3c2_distance", "m3c2_uncertainty",
                             "m3c2_significant", "m3c2_count1", "normal_z"})
        EXPECT_TRUE(out->field(name)) << name;
    EXPECT_NEAR(out->field("m3c2_distance")->get(1), 2.637, 0.001);  // PDAL and CloudCompare

    const CliRun bad = run(args + " --output " + path("o.ply") + " --removed " + path("g.ply"));
    EXPECT_NE(bad.exit_code, 0);
    EXPECT_EQ(lines(bad.err), 1) << bad.err;
    EXPECT_NE(bad.err.find("--removed"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(path("o.ply")));
    EXPECT_FALSE(fs::exists(path("g.ply")));

    const CliRun c2c = run("detect --method c2c --reference " + dir + "autzen-bmx-2010.las" +
                           " --scan " + dir + "autzen-bmx-2023.las --cores " + dir +
                           "autzen-bmx-cores.txt --output " + path("o.ply"));
    EXPECT_NE(c2c.exit_code, 0);
    EXPECT_NE(c2c.err.find("does not take core points"), std::string::npos) << c2c.err;
}
