// `mapdiff sequence --align` on a simulated office sortie (`mapdiff simulate`): with the
// estimated poses (7 cm, 0.5 deg of localisation error per scan) and --align icp, c2c's per-point
// agreement with the truth labels (kappa over every scan) is close to the run with the true
// poses and far above the run with the estimated poses as given; the poses used are the true
// ones. A scan whose alignment fails is detected in its given pose, with one warning line, and
// counted.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>

#include "cli_test_util.hpp"
#include "mapdiff/eval/metrics.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/trajectory_io.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;

namespace {

class SequenceAlign : public ::testing::TestWithParam<int> {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() /
               ("mapdiff_seqalign_" + std::to_string(GetParam()) + "_" +
                ::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(dir_);
        fs::create_directories(dir_);
        ASSERT_EQ(run("simulate --scenario office --seed " + std::to_string(GetParam()) +
                      " --output " + (dir_ / "sim").string()),
                  0);
    }
    void TearDown() override { fs::remove_all(dir_); }

    int run(const std::string& args, std::string* err = nullptr) {
        const test::CliRun r = test::run_cli(args, dir_);
        if (err) *err = r.err;
        return r.exit_code;
    }
    // c2c over the sortie with `poses`; returns the exit code.
    int sequence(const std::string& poses,
                 const std::string& out,
                 const std::string& extra,
                 std::string* err = nullptr) {
        return run("sequence --method c2c --threads 2 --reference " +
                       (dir_ / "sim" / "reference.ply").string() + " --scans " +
                       (dir_ / "sim" / "scans").string() + " --poses " + poses + " --output " +
                       (dir_ / out).string() + " " + extra,
                   err);
    }
    std::string poses(const char* name) const { return (dir_ / "sim" / name).string(); }
    // Cohen's kappa of the `change` fields of every output scan against the simulated truth.
    double kappa(const std::string& out) const {
        Confusion total;
        for (const auto& e : fs::directory_iterator(dir_ / "sim" / "scans")) {
            auto truth = io::read_cloud(e.path());
            auto pred = io::read_cloud(dir_ / out / "scans" / e.path().filename());
            EXPECT_TRUE(truth.ok() && pred.ok()) << e.path();
            if (!truth.ok() || !pred.ok()) return NAN;
            auto c = confusion(pred->field("change")->as<std::uint8_t>(),
                               truth->field("change")->as<std::uint8_t>());
            EXPECT_TRUE(c.ok());
            total.tp += c->tp;
            total.fp += c->fp;
            total.fn += c->fn;
            total.tn += c->tn;
        }
        return metrics(total).kappa;
    }
    nlohmann::json summary(const std::string& out) const {
        std::ifstream in(dir_ / out / "summary.json");
        return nlohmann::json::parse(in);
    }
    fs::path dir_;
};

}  // namespace

TEST_P(SequenceAlign, IcpRecoversTheTruePoseScores) {
    ASSERT_EQ(sequence(poses("poses_true.txt"), "true", ""), 0);
    ASSERT_EQ(sequence(poses("poses.txt"), "given", ""), 0);
    std::string err;
    ASSERT_EQ(sequence(poses("poses.txt"), "aligned", "--align icp", &err), 0) << err;
    const double k_true = kappa("true"), k_given = kappa("given"), k_aligned = kappa("aligned");
    std::printf("seed %d: kappa true %.3f, given %.3f, aligned %.3f\n", GetParam(), k_true, k_given,
                k_aligned);
    EXPECT_GT(k_aligned, k_given + 0.2);
    EXPECT_NEAR(k_aligned, k_true, 0.03);

    const nlohmann::json s = summary("aligned");
    EXPECT_EQ(s["alignment"]["method"], "icp");
    EXPECT_EQ(s["alignment"]["fell_back"], 0);
    EXPECT_EQ(s["alignment"]["converged"].get<std::size_t>(), s["scans"].size());
    auto truth = io::read_trajectory(poses("poses_true.txt"));
    ASSERT_TRUE(truth.ok());
    for (std::size_t i = 0; i < s["scans"].size(); ++i) {
        const auto& used = s["scans"][i]["pose_used"];
        const Eigen::Vector3d t(used[0], used[1], used[2]);
        EXPECT_LT((t - (*truth)[i].pose.translation()).norm(), 0.02) << "scan " << i;
        EXPECT_TRUE(s["scans"][i]["alignment"]["used"].get<bool>());
    }
}

// Scan 1's given pose 30 m off: the alignment cannot converge there, so that scan is detected in
// its given pose with a warning naming it, and the summary counts it; the others align.
TEST_P(SequenceAlign, FailedAlignmentFallsBackToTheGivenPose) {
    auto given = io::read_trajectory(poses("poses.txt"));
    ASSERT_TRUE(given.ok());
    ASSERT_EQ(given->size(), 3u);
    std::ofstream f(dir_ / "far.txt");
    f << std::setprecision(17);
    for (std::size_t i = 0; i < given->size(); ++i) {
        const Eigen::Isometry3d& p = (*given)[i].pose;
        const Eigen::Vector3d t = p.translation() + Eigen::Vector3d(i == 1 ? 30.0 : 0.0, 0, 0);
        const Eigen::Quaterniond q(p.linear());
        f << i << ' ' << t.x() << ' ' << t.y() << ' ' << t.z() << ' ' << q.x() << ' ' << q.y()
          << ' ' << q.z() << ' ' << q.w() << '\n';
    }
    f.close();
    std::string err;
    ASSERT_EQ(sequence((dir_ / "far.txt").string(), "far", "--align icp", &err), 0) << err;
    EXPECT_NE(err.find("000001.ply: --align icp: did not converge"), std::string::npos) << err;
    EXPECT_NE(err.find("detected in the given pose"), std::string::npos) << err;
    const nlohmann::json s = summary("far");
    EXPECT_EQ(s["alignment"]["fell_back"], 1);
    EXPECT_EQ(s["alignment"]["converged"], 2);
    EXPECT_FALSE(s["scans"][1]["alignment"]["used"].get<bool>());
    EXPECT_NEAR(s["scans"][1]["pose_used"][0].get<double>(),
                (*given)[1].pose.translation().x() + 30.0, 1e-6);
}

INSTANTIATE_TEST_SUITE_P(Seeds, SequenceAlign, ::testing::Values(2, 3));

TEST(SequenceAlignFlags, AlignSettingsNeedAlign) {
    const fs::path dir = fs::temp_directory_path() / "mapdiff_seqalign_flags";
    const test::CliRun r = test::run_cli(
        "sequence --method c2c --reference r.ply --scans s --poses p.txt --output o "
        "--align-chain",
        dir);
    fs::remove_all(dir);
    EXPECT_NE(r.exit_code, 0);
    EXPECT_NE(r.err.find("need --align"), std::string::npos) << r.err;
}
