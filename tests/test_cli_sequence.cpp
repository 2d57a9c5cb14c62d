// `mapdiff sequence` on the built binary: scans given in their own frames with TUM poses, the
// per-scan outputs in order, the change map (points for c2c, votes for ndt-class), and bad input
// (pose count, unreadable scan) giving one error line and no output at all.

#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cli_test_util.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_forest.hpp"
#include "plate_sortie_test_util.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;

namespace {

// A 3 m x 3 m floor every 2 cm, plus (in the scans) a 0.4 m cube's top and sides at (1.5, 1.5).
PointCloud floor_with(bool cube) {
    PointCloud c;
    for (int i = 0; i < 150; ++i)
        for (int j = 0; j < 150; ++j) c.points.emplace_back(0.02f * i, 0.02f * j, 0.0f);
    if (cube)
        for (int i = 0; i < 20; ++i)
            for (int j = 0; j < 20; ++j) {
                const float a = 1.3f + 0.02f * i, b = 1.3f + 0.02f * j, h = 0.02f * j;
                c.points.emplace_back(a, b, 0.4f);  // top
                c.points.emplace_back(a, 1.3f, h);  // side y = 1.3
                c.points.emplace_back(1.3f, a, h);  // side x = 1.3
            }
    c.width = static_cast<std::uint32_t>(c.points.size());
    return c;
}

PointCloud shifted(PointCloud c, const Eigen::Vector3f& by) {
    for (auto& p : c.points) p += by;
    return c;
}

class Sequence : public ::testing::Test {
  protected:
    void SetUp() override {
        dir_ = fs::temp_directory_path() /
               std::string("mapdiff_seq_")
                   .append(::testing::UnitTest::GetInstance()->current_test_info()->name());
        fs::remove_all(dir_);
        fs::create_directories(dir_ / "scans");
        ASSERT_TRUE(io::write_cloud(dir_ / "ref.ply", floor_with(false)).ok());
        // Scan k is stored in a sensor frame 1 m * k along x: its pose adds that back.
        for (int k = 0; k < 3; ++k) {
            const PointCloud s = shifted(floor_with(true), {-1.0f * k, 0, 0});
            ASSERT_TRUE(
                io::write_cloud(
                    dir_ / "scans" / std::string("s").append(std::to_string(k)).append(".ply"), s)
                    .ok());
        }
        std::ofstream(dir_ / "poses.txt") << "# t x y z qx qy qz qw\n"
                                             "0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 1\n"
                                             "0.2 2 0 0 0 0 0 1\n";
    }
    void TearDown() override { fs::remove_all(dir_); }

    int run(const std::string& args, std::string* err = nullptr) {
        const test::CliRun r = test::run_cli(args, dir_);
        if (err) *err = r.err;
        return r.exit_code;
    }
    std::string args(const std::string& method) const {
        return "sequence --method " + method + " --reference " + (dir_ / "ref.ply").string() +
               " --scans " + (dir_ / "scans").string() + " --poses " +
               (dir_ / "poses.txt").string() + " --output " + (dir_ / "out").string();
    }
    nlohmann::json summary() const {
        std::ifstream in(dir_ / "out" / "summary.json");
        return nlohmann::json::parse(in);
    }
    fs::path dir_;
};

constexpr std::size_t kCube = 3 * 20 * 20;
constexpr std::size_t kFloor = 150 * 150;

}  // namespace

TEST_F(Sequence, C2CWritesEachScanAndTheUnionOfChangedPoints) {
    ASSERT_EQ(run(args("c2c") + " --set threshold_m=0.05"), 0);
    const nlohmann::json s = summary();
    ASSERT_EQ(s["scans"].size(), 3u);
    for (int k = 0; k < 3; ++k) {
        char name[32];
        std::snprintf(name, sizeof name, "%06d.ply", k);
        auto out = io::read_cloud(dir_ / "out" / "scans" / name);
        ASSERT_TRUE(out.ok()) << out.error().message;
        ASSERT_EQ(out->size(), kFloor + kCube);
        // The cube (points from kFloor on, above 5 cm) is new, the floor is not: poses applied.
        const Field* change = out->field("change");
        std::size_t floor_new = 0, cube_new = 0;
        for (std::size_t i = 0; i < out->size(); ++i)
            (i < kFloor ? floor_new : cube_new) += static_cast<std::size_t>(change->get(i));
        EXPECT_EQ(floor_new, 0u) << name;
        EXPECT_GT(cube_new, kCube * 8 / 10) << name;
        EXPECT_EQ(s["scans"][k]["changed"].get<std::size_t>(), cube_new);
    }
    auto map = io::read_cloud(dir_ / "out" / "change_map.ply");
    ASSERT_TRUE(map.ok());
    EXPECT_EQ(map->size(), s["totals"]["changed"].get<std::size_t>());
    for (const auto& p : map->points) EXPECT_NEAR(p.x(), 1.5, 0.25);  // all in the reference frame
    EXPECT_FALSE(fs::exists(dir_ / "out" / "scans" / "000003.ply"));
}

TEST_F(Sequence, NdtClassVotesAcrossScans) {
    ASSERT_EQ(run(args("ndt-class")), 0);
    const nlohmann::json s = summary();
    EXPECT_EQ(s["change_map"]["entries_are"], "voxel centres (votes)");
    auto map = io::read_cloud(dir_ / "out" / "change_map.ply");
    ASSERT_TRUE(map.ok());
    ASSERT_NE(map->field("votes_new"), nullptr);
    // Three sightings of the cube: its voxels pass vote_threshold 3, and only near the cube.
    std::size_t changed = 0;
    for (std::size_t i = 0; i < map->size(); ++i)
        if (map->field("change")->get(i) > 0) {
            ++changed;
            EXPECT_NEAR(map->points[i].x(), 1.5, 0.6);
            EXPECT_NEAR(map->points[i].y(), 1.5, 0.6);
        }
    EXPECT_GT(changed, 0u);
    EXPECT_EQ(s["change_map"]["changed"].get<std::size_t>(), changed);
    // The first scan alone has one vote per voxel: below the threshold, nothing reported yet.
    EXPECT_EQ(s["scans"][0]["changed"].get<std::size_t>(), 0u);
    EXPECT_GT(s["scans"][2]["changed"].get<std::size_t>(), 0u);
}

// occupancy maps its clusters over the sortie: the cube, seen by all three scans, is confirmed
// with n_overlap 2 when the third scan supports it (printed then, not before), and never with
// n_overlap 3; the change map holds the confirmed clusters' points, all on the cube; the stage
// table is printed at the end.
TEST_F(Sequence, OccupancyConfirmsTheCubeWhenSeenOftenEnough) {
    const std::string occ = args("occupancy") +
                            " --set reference_origin='1.5 1.5 1' --set ground=false"
                            " --set sigma_azimuth_deg=0.25 --set sigma_elevation_deg=0.25"
                            // The cube's faces are sampled whole, its far side behind its near
                            // side on the same rays, which no sensor returns: the veil filter
                            // would take the far side for mixed pixels.
                            " --set veil_filter=false";
    const test::CliRun r = test::run_cli(occ + " --n-overlap 2", dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    EXPECT_EQ(r.out.find("scan 0:"), std::string::npos) << r.out;
    EXPECT_EQ(r.out.find("scan 1:"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("scan 2: appearing change confirmed (support"), std::string::npos)
        << r.out;
    EXPECT_NE(r.out.find("clustering"), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("raycast"), std::string::npos) << r.out;
    const nlohmann::json s = summary();
    ASSERT_GE(s["changes"]["confirmed"].size(), 1u);
    for (const auto& c : s["changes"]["confirmed"]) {
        EXPECT_EQ(c["direction"], "appearing");
        EXPECT_NEAR(c["box_min"][0].get<double>(), 1.3, 0.1);
        EXPECT_NEAR(c["box_max"][1].get<double>(), 1.7, 0.1);
    }
    EXPECT_EQ(s["change_map"]["entries_are"], "members of confirmed change clusters");
    auto map = io::read_cloud(dir_ / "out" / "change_map.ply");
    ASSERT_TRUE(map.ok()) << map.error().message;
    ASSERT_GT(map->size(), 100u);
    for (const auto& p : map->points) {
        EXPECT_NEAR(p.x(), 1.5, 0.25);
        EXPECT_NEAR(p.y(), 1.5, 0.25);
    }
    EXPECT_NE(test::slurp(dir_ / "out" / "changes.log").find("confirmed"), std::string::npos);

    EXPECT_EQ(s["changes"]["evidence_min"].get<double>(), 0.0);  // T_med: the paper's rule

    fs::remove_all(dir_ / "out");
    const test::CliRun three = test::run_cli(occ + " --n-overlap 3", dir_);
    ASSERT_EQ(three.exit_code, 0) << three.err;
    EXPECT_EQ(three.out.find("confirmed"), std::string::npos) << three.out;
    EXPECT_EQ(summary()["changes"]["confirmed"].size(), 0u);

    // The evidence rule: three scores of at most 1 never reach 3.5, so nothing is confirmed.
    fs::remove_all(dir_ / "out");
    const test::CliRun strict = test::run_cli(occ + " --n-overlap 2 --evidence 3.5", dir_);
    ASSERT_EQ(strict.exit_code, 0) << strict.err;
    EXPECT_EQ(strict.out.find("confirmed"), std::string::npos) << strict.out;
    EXPECT_EQ(summary()["changes"]["evidence_min"].get<double>(), 3.5);

    // With the forest, the evidence minimum saved with its operating point is the default (the
    // shipped forest needs the ground and veil filters it was trained with).
    fs::remove_all(dir_ / "out");
    const test::CliRun forest =
        test::run_cli(args("occupancy") +
                          " --set reference_origin='1.5 1.5 1' --set sigma_azimuth_deg=0.25"
                          " --set sigma_elevation_deg=0.25 --set classifier=forest",
                      dir_);
    ASSERT_EQ(forest.exit_code, 0) << forest.err;
    auto shipped = occupancy::Forest::load(occupancy::forest_model_path(occupancy::Config{}));
    ASSERT_TRUE(shipped.ok()) << shipped.error().message;
    ASSERT_TRUE(summary().contains("changes"));
    EXPECT_EQ(summary()["changes"]["evidence_min"].get<double>(), shipped->evidence_min);
}

TEST_F(Sequence, PoseCountMismatchWritesNothing) {
    std::ofstream(dir_ / "poses.txt") << "0 0 0 0 0 0 0 1\n";
    std::string err;
    EXPECT_EQ(run(args("c2c"), &err), 1);
    EXPECT_NE(err.find("1 poses for 3 scans"), std::string::npos) << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1);
    EXPECT_FALSE(fs::exists(dir_ / "out"));
}

TEST_F(Sequence, BadScanInListWritesNothing) {
    std::ofstream(dir_ / "bad.ply") << "ply\nformat ascii 1.0\nelement vertex 5\n";
    std::ofstream(dir_ / "list.txt") << "scans/s0.ply\n# comment\nscans/s1.ply\nbad.ply\n";
    std::string a = args("c2c");
    a.replace(a.find((dir_ / "scans").string() + " "), (dir_ / "scans").string().size(),
              (dir_ / "list.txt").string());
    std::string err;
    EXPECT_EQ(run(a, &err), 1);
    EXPECT_NE(err.find("bad.ply"), std::string::npos) << err;
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1);
    EXPECT_FALSE(fs::exists(dir_ / "out"));
}

// detect --save-model / --model: the same verdicts from the saved model as from the reference,
// and one error line with no output for what a model file cannot serve.
TEST_F(Sequence, DetectWithSavedModelMatchesReference) {
    const std::string ref = (dir_ / "ref.ply").string(), scan = (dir_ / "scans/s0.ply").string();
    const std::string model = (dir_ / "m.ndt").string();
    const std::string base = "detect --method ndt-sdp --scan " + scan;
    ASSERT_EQ(run(base + " --reference " + ref + " --save-model " + model + " --output " +
                  (dir_ / "a.ply").string()),
              0);
    ASSERT_EQ(run(base + " --model " + model + " --output " + (dir_ / "b.ply").string()), 0);
    auto a = io::read_cloud(dir_ / "a.ply"), b = io::read_cloud(dir_ / "b.ply");
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->field("change")->bytes, b->field("change")->bytes);
    EXPECT_EQ(a->field("score")->bytes, b->field("score")->bytes);
    EXPECT_GT(a->field("change")->as<std::uint8_t>()[kFloor], 0);  // a cube point is new

    std::string err;
    const auto fails = [&](const std::string& args, const std::string& says) {
        EXPECT_EQ(run(args + " --output " + (dir_ / "c.ply").string(), &err), 1) << args;
        EXPECT_NE(err.find(says), std::string::npos) << err;
        EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
        EXPECT_FALSE(fs::exists(dir_ / "c.ply"));
    };
    fails(base + " --model " + model + " --removed " + (dir_ / "r.ply").string(),
          "--removed needs the reference points");
    fails(base + " --model " + model + " --set voxel_size_m=0.1", "model built with");
    fails("detect --method c2c --scan " + scan + " --reference " + ref + " --save-model " + model +
              "2",
          "method c2c has no model files");
    fails(base + " --model " + (dir_ / "absent.ndt").string(), "absent.ndt");
}

// --bag in any build: a build without ROS says so; one with ROS names the missing bag. Neither
// --scans nor --bag is an error too. One line, exit 1, no output.
TEST_F(Sequence, BagInputSaysWhatIsMissing) {
    const std::string base = "sequence --method c2c --reference " + (dir_ / "ref.ply").string() +
                             " --output " + (dir_ / "out").string();
    std::string err;
    EXPECT_EQ(
        run(base + " --bag " + (dir_ / "x.bag").string() + " --topic /points --pose-topic /pose",
            &err),
        1);
#if MAPDIFF_WITH_ROS
    EXPECT_NE(err.find("x.bag: no such file"), std::string::npos) << err;
#else
    EXPECT_NE(err.find("built without ROS"), std::string::npos) << err;
#endif
    EXPECT_EQ(std::count(err.begin(), err.end(), '\n'), 1) << err;
    EXPECT_FALSE(fs::exists(dir_ / "out"));
    EXPECT_EQ(run(base, &err), 1);
    EXPECT_NE(err.find("give --scans and --poses, or --bag"), std::string::npos) << err;
    EXPECT_FALSE(fs::exists(dir_ / "out"));
}

// Presence (--seen-in-place): on the plate sortie (plate_sortie_test_util.hpp) the plate, gone
// in scans 1 to 3, is confirmed at scan 3 with presence off (1); with 0.5 it is never mapped,
// since scan 0 saw it in place; the limit is recorded in summary.json. --retire-after 1 changes
// nothing here (the plate is seen gone in consecutive scans) and is recorded too.
TEST(SequencePresence, SeenInPlaceKeepsAPlateAnEarlierScanSawOutOfTheMap) {
    const fs::path dir = test::fresh_test_dir("mapdiff_seq_");
    test::write_plate_sortie(dir);
    auto summary = [&] {
        std::ifstream in(dir / "out" / "summary.json");
        return nlohmann::json::parse(in);
    };
    const test::CliRun off = test::run_cli(test::plate_sequence_args(dir, "1"), dir);
    ASSERT_EQ(off.exit_code, 0) << off.err;
    const nlohmann::json s = summary();
    ASSERT_EQ(s["changes"]["confirmed"].size(), 3u) << off.out;
    for (const auto& c : s["changes"]["confirmed"]) {
        EXPECT_EQ(c["direction"], "disappearing");
        EXPECT_NEAR(c["box_min"][0].get<double>(), 2.0, 0.05);  // on the plate
    }
    EXPECT_NE(off.out.find("scan 3: disappearing change confirmed"), std::string::npos);
    EXPECT_EQ(s["changes"]["max_seen_in_place"].get<double>(), 1.0);
    EXPECT_EQ(s["changes"]["retire_after_scans"].get<int>(), 0);

    fs::remove_all(dir / "out");
    const test::CliRun on = test::run_cli(test::plate_sequence_args(dir, "0.5"), dir);
    ASSERT_EQ(on.exit_code, 0) << on.err;
    EXPECT_EQ(on.out.find("confirmed"), std::string::npos) << on.out;
    EXPECT_EQ(summary()["changes"]["confirmed"].size(), 0u);
    EXPECT_EQ(summary()["changes"]["max_seen_in_place"].get<double>(), 0.5);

    fs::remove_all(dir / "out");
    const test::CliRun retiring =
        test::run_cli(test::plate_sequence_args(dir, "1") + " --retire-after 1", dir);
    ASSERT_EQ(retiring.exit_code, 0) << retiring.err;
    EXPECT_EQ(summary()["changes"]["confirmed"], s["changes"]["confirmed"]);
    EXPECT_EQ(summary()["changes"]["retire_after_scans"].get<int>(), 1);
    const test::CliRun bad =
        test::run_cli(test::plate_sequence_args(dir, "1") + " --retire-after -1", dir);
    EXPECT_NE(bad.exit_code, 0);
    EXPECT_NE(bad.err.find("--retire-after"), std::string::npos) << bad.err;
}
