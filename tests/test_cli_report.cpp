// mapdiff render and mapdiff report on the built binary, from a simulated scene (simulate, then
// detect --report): the PNG decoded back with stb_image (Debian libstb-dev, independent of the
// libpng writer) for its size and colours; the page's data block decoded back and compared with
// the detect output (every changed point kept, counts right, positions and scores as in the
// files); one error line and no file for bad input. The browser test is tests/report/.

#include <gtest/gtest.h>

#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#include <stb/stb_image.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "cli_test_util.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"

namespace fs = std::filesystem;
using namespace mapdiff;

namespace {

using test::run_cli;
using test::slurp;

// One simulated office and one c2c detection on its first scan, shared by the tests.
class ReportCli : public ::testing::Test {
  protected:
    static void SetUpTestSuite() {
        // One folder per process: CTest runs this suite's cases side by side.
        dir_ = fs::temp_directory_path() / ("mapdiff_report_cli_" + std::to_string(::getpid()));
        fs::remove_all(dir_);
        const auto sim = run_cli(
            "simulate --scenario office --seed 3 --output " + (dir_ / "sim").string(), dir_);
        ASSERT_EQ(sim.exit_code, 0) << sim.err;
        std::ifstream poses(dir_ / "sim" / "poses.txt");
        std::string line;
        while (std::getline(poses, line) && (line.empty() || line[0] == '#')) {
        }
        std::istringstream fields(line);
        double t;
        fields >> t;
        std::string pose, v;
        while (fields >> v) pose.append(pose.empty() ? "" : " ").append(v);
        const auto det = run_cli(
            "detect --method c2c --reference " + (dir_ / "sim" / "reference.ply").string() +
                " --scan " + (dir_ / "sim" / "scans" / "000000.ply").string() + " --scan-pose '" +
                pose + "' --output " + (dir_ / "out.ply").string() + " --removed " +
                (dir_ / "removed.ply").string() + " --report " + (dir_ / "result.json").string(),
            dir_);
        ASSERT_EQ(det.exit_code, 0) << det.err;
    }
    static void TearDownTestSuite() { fs::remove_all(dir_); }
    static fs::path dir_;
};
fs::path ReportCli::dir_;

PointCloud read(const fs::path& p) {
    auto c = io::read_cloud(p);
    EXPECT_TRUE(c.ok()) << c.error().message;
    return c.ok() ? std::move(*c) : PointCloud{};
}

std::vector<std::uint8_t> change_of(const PointCloud& c) {
    std::vector<std::uint8_t> out(c.size());
    for (std::size_t i = 0; i < c.size(); ++i) out[i] = c.field("change")->get(i) != 0;
    return out;
}

TEST_F(ReportCli, DetectRecordsItsFilesAndPose) {
    const auto report = nlohmann::json::parse(slurp(dir_ / "result.json"));
    ASSERT_TRUE(report.contains("files"));
    EXPECT_EQ(report["files"]["output"], fs::absolute(dir_ / "out.ply").string());
    EXPECT_EQ(report["files"]["removed"], fs::absolute(dir_ / "removed.ply").string());
    EXPECT_EQ(report["files"]["references"][0],
              fs::absolute(dir_ / "sim" / "reference.ply").string());
    EXPECT_EQ(report["scan_pose"].size(), 4u);
    EXPECT_EQ(report["scan_pose"][3], nlohmann::json({0.0, 0.0, 0.0, 1.0}));
}

// Colour classes as mapdiff render draws them: grey context, green appeared, red disappeared.
struct Counts {
    std::size_t grey = 0, green = 0, red = 0;
};
Counts classify(const unsigned char* rgb, int x0, int x1, int width, int height) {
    Counts n;
    for (int y = 0; y < height; ++y)
        for (int x = x0; x < x1; ++x) {
            const unsigned char* p = rgb + (std::size_t(y) * width + x) * 3;
            if (p[0] == p[1] && p[1] == p[2] && p[0] > 90) ++n.grey;
            if (p[0] == 57 && p[1] == 196 && p[2] == 90) ++n.green;
            if (p[0] == 224 && p[1] == 65 && p[2] == 58) ++n.red;
        }
    return n;
}

TEST_F(ReportCli, RenderWritesTwoViewsWithTheThreeColours) {
    const fs::path png = dir_ / "view.png";
    const auto r = run_cli("render " + (dir_ / "result.json").string() + " -o " + png.string() +
                               " --width 320 --height 240",
                           dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    int w = 0, h = 0, channels = 0;
    unsigned char* rgb = stbi_load(png.c_str(), &w, &h, &channels, 3);
    ASSERT_NE(rgb, nullptr) << stbi_failure_reason();
    EXPECT_EQ(w, 640);
    EXPECT_EQ(h, 240);
    const Counts top = classify(rgb, 0, 320, w, h), persp = classify(rgb, 320, 640, w, h);
    stbi_image_free(rgb);
    for (const Counts& c : {top, persp}) {
        EXPECT_GT(c.grey, 2000u);
        EXPECT_GT(c.green, 20u);
        EXPECT_GT(c.red, 20u);
    }
}

std::string unbase64(const std::string& s) {
    std::string out;
    std::uint32_t acc = 0;
    int bits = 0;
    for (char ch : s) {
        const char* digits = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
        const char* at = std::strchr(digits, ch);
        if (ch == '=' || !at) break;
        acc = (acc << 6) | std::uint32_t(at - digits);
        bits += 6;
        if (bits >= 8) {
            bits -= 8;
            out.push_back(char((acc >> bits) & 0xff));
        }
    }
    return out;
}
template <class T>
std::vector<T> typed(const nlohmann::json& b64) {
    const std::string bytes = unbase64(b64.get<std::string>());
    std::vector<T> v(bytes.size() / sizeof(T));
    std::memcpy(v.data(), bytes.data(), v.size() * sizeof(T));
    return v;
}

nlohmann::json page_data(const fs::path& html) {
    const std::string text = slurp(html);
    const std::string open = "<script id=\"mapdiff-data\" type=\"application/json\">";
    const std::size_t a = text.find(open), b = text.find("</script>", a);
    EXPECT_NE(a, std::string::npos);
    return nlohmann::json::parse(text.substr(a + open.size(), b - a - open.size()));
}

const nlohmann::json& layer(const nlohmann::json& result, const std::string& key) {
    for (const auto& l : result["layers"])
        if (l["key"] == key) return l;
    throw std::runtime_error("no layer " + key);
}

class ReportPage : public ReportCli {
  protected:
    void SetUp() override {
#if !MAPDIFF_HAVE_VIEWER
        GTEST_SKIP() << "built without the report viewer (node / web/node_modules missing)";
#endif
    }
};

TEST_F(ReportPage, KeepsEveryChangedPointAndThinsTheRest) {
    const PointCloud out = read(dir_ / "out.ply"), removed = read(dir_ / "removed.ply");
    const auto out_change = change_of(out), removed_change = change_of(removed);
    std::size_t appeared = 0, gone = 0;
    for (auto c : out_change) appeared += c;
    for (auto c : removed_change) gone += c;
    ASSERT_GT(appeared, 0u);
    ASSERT_GT(gone, 0u);
    const std::size_t budget = appeared + gone + 5000;
    ASSERT_LT(budget, out.size() + removed.size());

    const fs::path html = dir_ / "report.html";
    const auto r = run_cli("report " + (dir_ / "result.json").string() + " -o " + html.string() +
                               " --max-points " + std::to_string(budget),
                           dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto data = page_data(html);
    ASSERT_EQ(data["results"].size(), 1u);
    const auto& res = data["results"][0];

    // Every appeared point, exactly those, in file order, with its score and position.
    const auto& app = layer(res, "appeared");
    EXPECT_EQ(app["total"], appeared);
    EXPECT_EQ(app["shown"], appeared);
    const auto idx = typed<std::uint32_t>(app["indices"]);
    const auto xyz = typed<float>(app["positions"]);
    const auto score = typed<float>(app["scores"]);
    ASSERT_EQ(idx.size(), appeared);
    ASSERT_EQ(xyz.size(), 3 * appeared);
    ASSERT_EQ(score.size(), appeared);
    const auto report = nlohmann::json::parse(slurp(dir_ / "result.json"));
    Eigen::Isometry3d pose;
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) pose(i, j) = report["scan_pose"][i][j].get<double>();
    const PointCloud moved = transformed(out, pose);
    const Eigen::Vector3d origin(res["origin"][0], res["origin"][1], res["origin"][2]);
    for (std::size_t k = 0; k < idx.size(); ++k) {
        ASSERT_EQ(out_change[idx[k]], 1u);
        if (k) {
            ASSERT_LT(idx[k - 1], idx[k]);
        }
        EXPECT_FLOAT_EQ(score[k], static_cast<float>(out.field("score")->get(idx[k])));
        const Eigen::Vector3d world =
            origin + Eigen::Vector3d(xyz[3 * k], xyz[3 * k + 1], xyz[3 * k + 2]);
        EXPECT_LT((world - moved.world(idx[k])).norm(), 1e-4);
    }
    const auto& dis = layer(res, "disappeared");
    EXPECT_EQ(dis["total"], gone);
    EXPECT_EQ(dis["shown"], gone);
    for (auto i : typed<std::uint32_t>(dis["indices"])) ASSERT_EQ(removed_change[i], 1u);

    // The rest share what is left, so the page holds exactly the budget.
    const auto& ref = layer(res, "reference");
    const auto& scan = layer(res, "scan");
    EXPECT_EQ(ref["total"].get<std::size_t>() + gone, removed.size());
    EXPECT_EQ(scan["total"].get<std::size_t>() + appeared, out.size());  // office scans: all finite
    EXPECT_EQ(app["shown"].get<std::size_t>() + dis["shown"].get<std::size_t>() +
                  ref["shown"].get<std::size_t>() + scan["shown"].get<std::size_t>(),
              budget);
    for (auto i : typed<std::uint32_t>(ref["indices"])) ASSERT_EQ(removed_change[i], 0u);

    // Truth from the simulated inputs' change fields: metrics and curves for both sides.
    ASSERT_TRUE(res["evaluation"].contains("new_points"));
    ASSERT_TRUE(res["evaluation"].contains("gone_points"));
    const auto& m = res["evaluation"]["new_points"]["metrics"];
    EXPECT_EQ(m["tp"].get<std::size_t>() + m["fp"].get<std::size_t>(), appeared);
    EXPECT_GT(res["evaluation"]["new_points"]["pr"].size(), 1u);
    EXPECT_LE(res["evaluation"]["new_points"]["pr"].size(), 400u);
}

TEST_F(ReportPage, FewerSlotsThanChangedPointsShowOnlyChangedOnes) {
    const fs::path html = dir_ / "small.html";
    const auto r = run_cli("report " + (dir_ / "result.json").string() + " -o " + html.string() +
                               " --max-points 50 --no-truth",
                           dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto res = page_data(html)["results"][0];
    EXPECT_EQ(layer(res, "reference")["shown"], 0);
    EXPECT_EQ(layer(res, "scan")["shown"], 0);
    EXPECT_EQ(
        layer(res, "appeared")["shown"].get<int>() + layer(res, "disappeared")["shown"].get<int>(),
        50);
    EXPECT_TRUE(res["evaluation"].empty());
    // Self-contained: no URL is fetched, the viewer is inline.
    const std::string text = slurp(html);
    EXPECT_EQ(text.find("<script src"), std::string::npos);
    EXPECT_EQ(text.find("https://"), std::string::npos);
    EXPECT_NE(text.find("WebGLRenderer"), std::string::npos);
}

TEST_F(ReportPage, CarriesTheResultsClusterBoxes) {
    auto report = nlohmann::json::parse(slurp(dir_ / "result.json"));
    report["clusters"] = nlohmann::json::array({{{"id", 4},
                                                 {"appeared", false},
                                                 {"points", 12},
                                                 {"score", 0.5},
                                                 {"box_min", {1.0, 2.0, 0.0}},
                                                 {"box_max", {1.5, 2.25, 0.75}}}});
    std::ofstream(dir_ / "clusters.json") << report.dump();
    const fs::path html = dir_ / "clusters.html";
    const auto r = run_cli(
        "report " + (dir_ / "clusters.json").string() + " -o " + html.string() + " --no-truth",
        dir_);
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto res = page_data(html)["results"][0];
    ASSERT_EQ(res["clusters"].size(), 1u);
    const auto& c = res["clusters"][0];
    EXPECT_EQ(c["id"], 4);
    EXPECT_EQ(c["appeared"], false);
    // The display origin is the reference's, in which the boxes are given.
    EXPECT_EQ(c["box_min"], nlohmann::json({1.0, 2.0, 0.0}));
    EXPECT_EQ(c["box_max"], nlohmann::json({1.5, 2.25, 0.75}));
}

TEST_F(ReportCli, BadResultGivesOneLineAndNoFile) {
    std::ofstream(dir_ / "bad.json") << "{\"method\": \"c2c\"}";
    std::ofstream(dir_ / "notjson.json") << "PLY?";
    for (const std::string input : {"bad.json", "notjson.json", "missing.json"}) {
        for (const std::string cmd : {"report", "render"}) {
            const fs::path out = dir_ / (cmd + "_" + input + ".out");
            const auto r =
                run_cli(cmd + " " + (dir_ / input).string() + " -o " + out.string(), dir_);
            EXPECT_NE(r.exit_code, 0) << cmd << " " << input;
            EXPECT_NE(r.err.find(input), std::string::npos) << r.err;
            EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
            EXPECT_FALSE(fs::exists(out));
        }
    }
}

}  // namespace
