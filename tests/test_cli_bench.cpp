// `mapdiff bench` on the built binary: a small run writes results.json, results.csv, results.md
// and one curve per method and scenario, with the figures the JSON promises; bad flags (unknown
// method, scenario or parameter) give one error line, a non-zero exit and no output folder; a
// missing plot script is said on stderr and does not fail the run.

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli_test_util.hpp"

namespace fs = std::filesystem;
using mapdiff::test::fresh_test_dir;
using mapdiff::test::run_cli;
using mapdiff::test::slurp;

namespace {

// The office scenario is small (86 k reference points); frames=2 keeps it to a few scans.
const std::string kSmall =
    "bench --methods c2c,xor:voxel_size_m=0.2 --scenarios office --seeds 1,2 "
    "--scenario-set frames=2 --threads 1 ";

std::size_t lines(const std::string& s) {
    std::size_t n = 0;
    for (char c : s) n += c == '\n';
    return n;
}

}  // namespace

TEST(CliBench, WritesTheThreeFilesAndCurves) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_");
    const fs::path out = dir / "out";
    const auto r = run_cli(kSmall + "--no-plots --output " + out.string(), dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    for (const char* f : {"results.json", "results.csv", "results.md"})
        EXPECT_TRUE(fs::exists(out / f)) << f;
    EXPECT_FALSE(fs::exists(out / "curves" / "office_pr.png"));  // --no-plots

    const auto j = nlohmann::json::parse(slurp(out / "results.json"));
    EXPECT_TRUE(j["simulated"].get<bool>());
    ASSERT_EQ(j["results"].size(), 2u);
    const auto& c2c = j["results"][0];
    EXPECT_EQ(c2c["label"], "c2c");
    EXPECT_EQ(c2c["scenario"], "office");
    EXPECT_EQ(c2c["sequences"], 2);
    EXPECT_EQ(c2c["seeds"], nlohmann::json::array({1, 2}));
    EXPECT_GT(c2c["scans"].get<int>(), 0);
    for (const char* k : {"precision", "recall", "f1", "kappa", "tp", "fp", "fn", "tn"})
        EXPECT_TRUE(c2c["new_points"].contains(k)) << k;
    EXPECT_TRUE(c2c["new_voxels"].contains("precision"));
    EXPECT_GT(c2c["new_points"]["tp"].get<std::uint64_t>(), 0u);  // the office's novelties
    EXPECT_GT(c2c["time"]["scan_ms_median"].get<double>(), 0.0);
    EXPECT_GT(c2c["memory"]["peak_rss_mb"].get<double>(), 0.0);
    EXPECT_EQ(c2c["objects"].size(), 3u);  // person, box, cylinder
    EXPECT_EQ(c2c["per_seed"].size(), 2u);
    // The xor entry carries its setting in its label and its parameters.
    const auto& x = j["results"][1];
    EXPECT_EQ(x["label"], "xor:voxel_size_m=0.2");
    EXPECT_DOUBLE_EQ(x["parameters"]["voxel_size_m"].get<double>(), 0.2);

    for (const auto& row : j["results"]) {
        const fs::path curve = out / row["curve_file"].get<std::string>();
        ASSERT_TRUE(fs::exists(curve)) << curve;
        const std::string text = slurp(curve);
        EXPECT_EQ(text.substr(0, text.find('\n')), "threshold,precision,recall,fpr,tpr");
        EXPECT_GE(lines(text), 2u);
    }
    EXPECT_EQ(lines(slurp(out / "results.csv")), 3u);  // header + two rows
    const std::string md = slurp(out / "results.md");
    EXPECT_NE(md.find("| `c2c` |"), std::string::npos);
    EXPECT_NE(md.find("| `xor:voxel_size_m=0.2` |"), std::string::npos);
    EXPECT_NE(r.out.find("| `c2c` |"), std::string::npos);  // printed too
    // Nothing staged is left behind.
    for (const auto& e : fs::directory_iterator(out))
        EXPECT_EQ(e.path().filename().string().find(".mapdiff-partial"), std::string::npos);
}

TEST(CliBench, SameSeedSameFigures) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_");
    const std::string args =
        "bench --methods xor --scenarios office --seeds 3 --scenario-set frames=1 --threads 1 "
        "--no-plots --output ";
    ASSERT_EQ(run_cli(args + (dir / "a").string(), dir / "ra").exit_code, 0);
    ASSERT_EQ(run_cli(args + (dir / "b").string(), dir / "rb").exit_code, 0);
    const auto a = nlohmann::json::parse(slurp(dir / "a" / "results.json"));
    const auto b = nlohmann::json::parse(slurp(dir / "b" / "results.json"));
    EXPECT_EQ(a["results"][0]["new_points"], b["results"][0]["new_points"]);
    EXPECT_EQ(a["results"][0]["new_voxels"], b["results"][0]["new_voxels"]);
    EXPECT_EQ(slurp(dir / "a" / a["results"][0]["curve_file"].get<std::string>()),
              slurp(dir / "b" / b["results"][0]["curve_file"].get<std::string>()));
}

TEST(CliBench, BadFlagsGiveOneLineAndNoOutput) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_");
    struct Case {
        std::string args, says;
    } cases[] = {
        {"--methods c2c,nosuch --scenarios office", "unknown method 'nosuch'"},
        {"--methods c2c --scenarios nowhere", "unknown scenario 'nowhere'"},
        {"--methods c2c --scenarios office --scenario-set nokey=1", "unknown parameter 'nokey'"},
        {"--methods c2c --scenarios office --set xor.voxel_size_m=0.2", "no method xor"},
        {"--methods c2c --scenarios office --set c2c.nokey=2", "unknown parameter 'nokey'"},
        {"--methods c2c:threshold_m=abc --scenarios office", "threshold_m"},
        {"--methods c2c,c2c --scenarios office", "listed twice"},
        {"--methods c2c --scenarios office --seeds x", "seeds"},
    };
    int k = 0;
    for (const Case& c : cases) {
        const fs::path out = dir / ("out" + std::to_string(k++));
        const auto r = run_cli("bench " + c.args + " --output " + out.string(), dir);
        EXPECT_NE(r.exit_code, 0) << c.args;
        EXPECT_EQ(lines(r.err), 1u) << c.args << ": " << r.err;
        EXPECT_NE(r.err.find(c.says), std::string::npos) << c.args << ": " << r.err;
        EXPECT_FALSE(fs::exists(out)) << c.args;
    }
}

// A bad scenario value is only found when simulating: still no output.
TEST(CliBench, FailureMidRunLeavesNothing) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_");
    const fs::path out = dir / "out";
    const auto r = run_cli(
        "bench --methods c2c --scenarios office --scenario-set frames=1 "
        "--scenario-set sensor=nosuch --output " +
            out.string(),
        dir);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_EQ(lines(r.err), 1u) << r.err;
    EXPECT_FALSE(fs::exists(out));
}

// Plots are optional: a missing script or matplotlib is said on stderr, the run still succeeds.
TEST(CliBench, PlotsOrASkipNotice) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_");
    const std::string args =
        "bench --methods xor --scenarios office --scenario-set frames=1 --threads 1 --output ";
    {
        ::setenv("MAPDIFF_PLOT_SCRIPT", "/nonexistent/plot_curves.py", 1);
        const auto r = run_cli(args + (dir / "a").string(), dir / "ra");
        ::unsetenv("MAPDIFF_PLOT_SCRIPT");
        EXPECT_EQ(r.exit_code, 0) << r.err;
        EXPECT_NE(r.err.find("plots skipped"), std::string::npos) << r.err;
        EXPECT_TRUE(fs::exists(dir / "a" / "results.json"));
    }
    if (std::system("/usr/bin/python3 -c 'import matplotlib' >/dev/null 2>&1") != 0)
        GTEST_SKIP() << "/usr/bin/python3 has no matplotlib (scripts/setup.sh --peers)";
    {
        // A Python that cannot see Debian's modules (-S: no site-packages) stands for one
        // without matplotlib.
        const fs::path wrapper = dir / "python-without-site";
        std::ofstream(wrapper) << "#!/bin/sh\nexec /usr/bin/python3 -S \"$@\"\n";
        fs::permissions(wrapper, fs::perms::owner_all);
        ::setenv("MAPDIFF_PYTHON", wrapper.c_str(), 1);
        const auto r = run_cli(args + (dir / "b").string(), dir / "rb");
        ::unsetenv("MAPDIFF_PYTHON");
        EXPECT_EQ(r.exit_code, 0) << r.err;
        EXPECT_NE(r.err.find("plots skipped: matplotlib is not installed"), std::string::npos)
            << r.err;
        EXPECT_FALSE(fs::exists(dir / "b" / "curves" / "office_pr.png"));
    }
    const auto r = run_cli(args + (dir / "c").string(), dir / "rc");
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(r.err.find("plots skipped"), std::string::npos) << r.err;
    EXPECT_TRUE(fs::exists(dir / "c" / "curves" / "office_pr.png"));
    EXPECT_TRUE(fs::exists(dir / "c" / "curves" / "office_roc.png"));
}

// --align: every scan aligned from its estimated pose first; the office's scans see a room, so
// they converge, and the tally lands in results.json with the position error before and after.
TEST(CliBench, AlignTalliesEveryScan) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_align_");
    const fs::path out = dir / "out";
    const auto r = run_cli(
        "bench --methods c2c --scenarios office --seeds 1 --scenario-set frames=2 --align icp "
        "--no-plots --output " +
            out.string(),
        dir);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto j = nlohmann::json::parse(slurp(out / "results.json"));
    ASSERT_TRUE(j.contains("alignment"));
    EXPECT_EQ(j["alignment"]["method"], "icp");
    const auto& t = j["alignment"]["sequences"][0]["tally"];
    EXPECT_EQ(t["converged"].get<int>(), j["results"][0]["scans"].get<int>()) << t.dump();
    EXPECT_EQ(t["not_converged_kept_estimate"].get<int>(), 0);
    // The scenario's localisation error (about 10 cm) is gone after alignment.
    EXPECT_GT(t["median_error_before_m"].get<double>(), 0.02);
    EXPECT_LT(t["median_error_after_m"].get<double>(), 0.02);
    EXPECT_NE(run_cli("bench --methods c2c --scenarios office --align bogus --output " +
                          (dir / "bad").string(),
                      dir)
                  .exit_code,
              0);
    EXPECT_FALSE(fs::exists(dir / "bad"));
}

// bench judges each scan as `mapdiff sequence` does, its sensor at the scan's frame origin in the
// estimated pose: occupancy casts its rays from there (without it, from the world origin: 1,438
// points flagged here instead of 2,100). The oracle is sequence on the same scene's files.
TEST(CliBench, OccupancyCastsFromEachScansSensorAsSequenceDoes) {
    const fs::path dir = fresh_test_dir("mapdiff_bench_");
    const fs::path sim = dir / "sim";
    ASSERT_EQ(
        run_cli("simulate --scenario office --seed 3 --set frames=2 --output " + sim.string(), dir)
            .exit_code,
        0);
    const auto seq =
        run_cli("sequence --method occupancy --reference " + (sim / "reference.ply").string() +
                    " --reference-scans " + (sim / "reference_scans").string() +
                    " --reference-poses " + (sim / "reference_poses.txt").string() + " --scans " +
                    (sim / "scans").string() + " --poses " + (sim / "poses.txt").string() +
                    " --threads 1 --output " + (dir / "seq").string(),
                dir);
    ASSERT_EQ(seq.exit_code, 0) << seq.err;
    const auto bench = run_cli(
        "bench --methods occupancy --scenarios office --seeds 3 --scenario-set frames=2 "
        "--threads 1 --no-plots --output " +
            (dir / "bench").string(),
        dir);
    ASSERT_EQ(bench.exit_code, 0) << bench.err;
    const auto s = nlohmann::json::parse(slurp(dir / "seq" / "summary.json"));
    const auto b = nlohmann::json::parse(slurp(dir / "bench" / "results.json"));
    const auto& points = b["results"][0]["new_points"];
    const auto flagged = points["tp"].get<std::uint64_t>() + points["fp"].get<std::uint64_t>();
    EXPECT_GT(flagged, 0u);
    EXPECT_EQ(flagged, s["totals"]["changed"].get<std::uint64_t>());
    EXPECT_EQ(b["results"][0]["scans"].get<int>(), s["totals"]["scans"].get<int>());
}
