// mapdiff detect --method occupancy with several --reference files: the map is built scan by
// scan, each cast from its own sensor pose (Detector::build_from_scans), and the command's output
// is the library's on the same scans; a reference without a sensor pose is an error naming it.

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "cli_test_util.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;
namespace fs = std::filesystem;

namespace {

std::string pose_text(const Eigen::Isometry3d& pose) {
    const Eigen::Quaterniond q(pose.linear());
    char text[256];
    std::snprintf(text, sizeof text, "'%.17g %.17g %.17g %.17g %.17g %.17g %.17g'",
                  pose.translation().x(), pose.translation().y(), pose.translation().z(), q.x(),
                  q.y(), q.z(), q.w());
    return text;
}

std::vector<std::uint8_t> change_of(const fs::path& file) {
    auto cloud = io::read_cloud(file);
    EXPECT_TRUE(cloud.ok()) << file;
    if (!cloud.ok() || !cloud->field("change")) return {};
    const auto c = cloud->field("change")->as<std::uint8_t>();
    return {c.begin(), c.end()};
}

}  // namespace

TEST(CliOccupancy, SeveralReferencesAreCastEachFromItsOwnSensor) {
    const fs::path dir = test::fresh_test_dir("mapdiff_cli_occ_");
    // The road scenario's three TLS stations, coarse, and its first stereo frame, whose depth
    // reaches the boxes only uncapped (they stand more than the default 5.4 m cap away).
    auto sim = sim::simulate_scenario(
        "road", 1, {{"tls_step_deg", "1.2"}, {"frames", "1"}, {"max_range_m", "20"}}, {});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    ASSERT_GE(sim->reference_scans.size(), 2u);
    std::vector<PointCloud> scans;
    std::string references;
    for (std::size_t k = 0; k < sim->reference_scans.size(); ++k) {
        PointCloud c =
            transform_to_origin(sim->reference_scans[k], sim->stations[k], sim->reference.origin);
        c.sensor_pose = sim->stations[k];
        const fs::path file = dir / ("ref" + std::to_string(k) + ".ply");
        ASSERT_TRUE(io::write_cloud(file, c).ok());
        references.append(" --reference ").append(file.string());
        scans.push_back(std::move(c));
    }
    const auto& frame = sim->scans.front();
    ASSERT_TRUE(io::write_cloud(dir / "scan.ply", frame.cloud).ok());

    const test::CliRun run = test::run_cli(
        "detect --method occupancy --set clusters=false" + references + " --scan " +
            (dir / "scan.ply").string() + " --scan-pose " + pose_text(frame.estimated_pose) +
            " --output " + (dir / "out.ply").string() + " --removed " + (dir / "gone.ply").string(),
        dir);
    ASSERT_EQ(run.exit_code, 0) << run.err;

    // The library on the same scans (read back, as the command read them).
    std::vector<PointCloud> read;
    for (std::size_t k = 0; k < scans.size(); ++k) {
        auto c = io::read_cloud(dir / ("ref" + std::to_string(k) + ".ply"));
        ASSERT_TRUE(c.ok());
        read.push_back(std::move(c).value());
    }
    auto scan = io::read_cloud(dir / "scan.ply");
    ASSERT_TRUE(scan.ok());
    // Per point, before clustering: the test is about the map, not the cluster classifier.
    auto detector = make_detector("occupancy", {{"clusters", "false"}});
    ASSERT_TRUE(detector.ok());
    auto model = (*detector)->build_from_scans(read, {});
    ASSERT_TRUE(model.ok()) << model.error().message;
    auto want = detect_with_model(**detector, **model, 0, *scan, frame.estimated_pose, {});
    ASSERT_TRUE(want.ok()) << want.error().message;
    EXPECT_EQ(change_of(dir / "out.ply"), want->scan_change);
    EXPECT_EQ(change_of(dir / "gone.ply"), want->reference_change);
    std::size_t changed = 0;
    for (auto c : want->scan_change) changed += c;
    EXPECT_GT(changed, 0u);  // the boxes that appeared
    EXPECT_GT(want->reference_change.size(), 1000u);

    // A reference without a sensor pose: one line naming it, no output.
    PointCloud bare = read.front();
    bare.sensor_pose.reset();
    ASSERT_TRUE(io::write_cloud(dir / "bare.ply", bare).ok());
    const test::CliRun bad = test::run_cli(
        "detect --method occupancy --reference " + (dir / "bare.ply").string() + references +
            " --scan " + (dir / "scan.ply").string() + " --output " + (dir / "bad.ply").string(),
        dir);
    EXPECT_NE(bad.exit_code, 0);
    EXPECT_NE(bad.err.find("bare.ply: no sensor pose"), std::string::npos) << bad.err;
    EXPECT_FALSE(fs::exists(dir / "bad.ply"));
}

// mapdiff train --model scores a saved forest: a missing file is one line naming it, before any
// sortie is simulated (frames=1 keeps a regression short), and the model is never rewritten.
TEST(CliOccupancy, TrainWithASavedModelChecksItFirst) {
    const fs::path dir = test::fresh_test_dir("mapdiff_cli_train_");
    const std::string common = " --scenario plant --test-seeds 3 --scenario-set frames=1";
    const test::CliRun missing =
        test::run_cli("train --model " + (dir / "none.json").string() + common, dir);
    EXPECT_NE(missing.exit_code, 0);
    EXPECT_NE(missing.err.find("none.json: cannot open the file"), std::string::npos)
        << missing.err;
    EXPECT_EQ(missing.out.find("clusters:"), std::string::npos) << missing.out;

    const test::CliRun both = test::run_cli("train --model " + (dir / "none.json").string() +
                                                " --output " + (dir / "out.json").string() + common,
                                            dir);
    EXPECT_NE(both.exit_code, 0);
    EXPECT_NE(both.err.find("--model"), std::string::npos) << both.err;
    EXPECT_FALSE(fs::exists(dir / "out.json"));
}

// The forest and mapping options of mapdiff train are checked before any sortie is simulated.
TEST(CliOccupancy, TrainRejectsBadBalanceAndEvidenceFirst) {
    const fs::path dir = test::fresh_test_dir("mapdiff_cli_train_opts_");
    const std::string common =
        " --scenario plant --seeds 1-2 --test-seeds 3 --scenario-set frames=1";
    struct Case {
        std::string args, message;
    };
    for (const Case& c :
         {Case{" --object-balance 2", "--object-balance: must be in [0, 1]"},
          Case{" --evidence 1,x", "--evidence: '1,x' is not a list of numbers"},
          Case{" --evidence -1", "evidence_min must be finite and >= 0"},
          Case{" --evidence 0,1.5", "--evidence: several values need --choose-on-train"}}) {
        const test::CliRun r = test::run_cli("train" + common + c.args, dir);
        EXPECT_NE(r.exit_code, 0) << c.args;
        EXPECT_NE(r.err.find(c.message), std::string::npos) << c.args << ": " << r.err;
        EXPECT_EQ(r.out.find("clusters:"), std::string::npos) << r.out;
    }
}

// train --cache: a cached sortie gives the model and printout a fresh one gives (the oracle is
// the run without the cache), a setting that makes clusters is part of the key, and a truncated
// cache file is one clear error with no model written.
TEST(CliOccupancy, TrainCacheGivesTheFreshRunsModel) {
    const fs::path dir = test::fresh_test_dir("mapdiff_cli_train_cache_");
    const std::string common =
        " --scenario office --seeds 1 --test-seeds 2 --scenario-set "
        "frames=2 --threads 1 --cache " +
        (dir / "cache").string();
    auto train = [&](const std::string& args, const std::string& model) {
        return test::run_cli("train" + args + " --output " + (dir / model).string(), dir);
    };
    // Lines that name where the clusters came from and the model file differ by design.
    auto body = [](const std::string& out) {
        std::string kept;
        std::istringstream in(out);
        for (std::string line; std::getline(in, line);)
            if (line.find("clusters from") == std::string::npos && line.rfind("model: ", 0) != 0)
                kept += line + "\n";
        return kept;
    };
    const test::CliRun fresh = train(common, "fresh.json");
    ASSERT_EQ(fresh.exit_code, 0) << fresh.err;
    EXPECT_EQ(fresh.out.find("clusters from"), std::string::npos);
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir / "cache")) files.push_back(e.path());
    ASSERT_EQ(files.size(), 2u);  // one per seed

    const test::CliRun cached = train(common, "cached.json");
    ASSERT_EQ(cached.exit_code, 0) << cached.err;
    EXPECT_NE(cached.out.find("office seed 1: clusters from"), std::string::npos) << cached.out;
    EXPECT_NE(cached.out.find("office seed 2: clusters from"), std::string::npos) << cached.out;
    EXPECT_EQ(body(cached.out), body(fresh.out));
    EXPECT_EQ(test::slurp(dir / "cached.json"), test::slurp(dir / "fresh.json"));

    const test::CliRun uncached = test::run_cli(
        "train --scenario office --seeds 1 --test-seeds 2 --scenario-set frames=2 "
        "--threads 1 --output " +
            (dir / "plain.json").string(),
        dir);
    ASSERT_EQ(uncached.exit_code, 0) << uncached.err;
    EXPECT_EQ(test::slurp(dir / "plain.json"), test::slurp(dir / "fresh.json"));

    const test::CliRun other = train(common + " --set k=5", "other.json");
    ASSERT_EQ(other.exit_code, 0) << other.err;
    EXPECT_EQ(other.out.find("clusters from"), std::string::npos) << other.out;

    fs::resize_file(files[0], fs::file_size(files[0]) / 2);
    const test::CliRun truncated = train(common, "truncated.json");
    EXPECT_NE(truncated.exit_code, 0);
    EXPECT_NE(truncated.err.find("a cached sortie file is truncated; delete it"), std::string::npos)
        << truncated.err;
    EXPECT_FALSE(fs::exists(dir / "truncated.json"));

    // A count larger than the file (here the key's length) is corruption, not an allocation.
    fs::remove(files[0]);  // the truncated one: simulated again, so the corrupt one is met
    {
        std::fstream f(files[1], std::ios::in | std::ios::out | std::ios::binary);
        const std::uint64_t huge = ~std::uint64_t{0} >> 1;
        f.write(reinterpret_cast<const char*>(&huge), sizeof huge);
    }
    const test::CliRun corrupt = train(common, "corrupt.json");
    EXPECT_NE(corrupt.exit_code, 0);
    EXPECT_NE(corrupt.err.find("a cached sortie file is corrupt; delete it"), std::string::npos)
        << corrupt.err;
    EXPECT_FALSE(fs::exists(dir / "corrupt.json"));
}
