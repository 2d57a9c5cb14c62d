// Every point-cloud file of the real data folder (../shared/data/real, see its README) reads
// through read_cloud with the point count its README gives, or, where the README says "about",
// the count its own header declares (read here independently of the readers).
// octomap-fr079 (scan.dat.bz2, geb079.bt) is left to the OctoMap reader.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::io {
namespace {

namespace fs = std::filesystem;

const fs::path kRoot = MAPDIFF_REAL_DATA;

#define SKIP_WITHOUT_REAL_DATA()  \
    if (!fs::is_directory(kRoot)) \
    GTEST_SKIP() << "real data folder " << kRoot.string() << " is absent; skipping"

std::string slurp(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    return s.str();
}

template <class T>
T at(const std::string& s, std::size_t offset) {
    T v;
    std::memcpy(&v, s.data() + offset, sizeof(T));
    return v;
}

// LAS public header count: the 64-bit one from 1.4 on, else the legacy 32-bit one.
std::uint64_t las_header_count(const std::string& bytes) {
    if (bytes[25] >= 4 && at<std::uint64_t>(bytes, 247) != 0) return at<std::uint64_t>(bytes, 247);
    return at<std::uint32_t>(bytes, 107);
}

// The POINTS line of a PCD header.
std::uint64_t pcd_header_points(const fs::path& p) {
    std::ifstream in(p, std::ios::binary);
    std::string line;
    while (std::getline(in, line) && line.rfind("DATA", 0) != 0)
        if (line.rfind("POINTS ", 0) == 0) return std::stoull(line.substr(7));
    return 0;
}

// Non-empty lines, less one when the first starts with a letter or a quote (a header).
std::uint64_t text_rows(const fs::path& p, bool* has_header) {
    std::ifstream in(p);
    std::string line;
    std::uint64_t rows = 0;
    bool first = true;
    *has_header = false;
    while (std::getline(in, line)) {
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        const char c = line[line.find_first_not_of(" \t")];
        if (first && (std::isalpha(static_cast<unsigned char>(c)) || c == '"'))
            *has_header = true;
        else
            ++rows;
        first = false;
    }
    return rows;
}

struct Expectation {
    const char* path;
    std::uint64_t readme_count;  // 0 where the README gives none or only "about"
};

// Paths relative to the real data folder, with the counts of its README.
const Expectation kFiles[] = {
    {"pdal-autzen/autzen-bmx-2010.las", 829},
    {"pdal-autzen/autzen-bmx-2023.las", 687},
    {"pdal-autzen/autzen_trim.las", 110000},
    {"pdal-autzen/autzen-bmx-largersample.txt", 103},
    {"pdal-autzen/autzen-bmx-m3c2.txt", 103},
    {"pdal-autzen/autzen-bmx-cc.txt", 103},
    {"pdal-autzen/autzen-bmx-cores.txt", 3},
    {"laspy/simple.las", 1065},
    {"laspy/vegetation_1_3.las", 10683},
    {"las-reader/Haystack_Rock.las", 21932},
    {"pcl-terrain/samp11-utm.pcd", 38010},
    {"pcl-terrain/samp11-utm-ground.pcd", 21786},
    {"pcl-room/room_scan1.pcd", 0},  // "about 112k"
    {"pcl-room/room_scan2.pcd", 0},
    {"fast_gicp-velodyne/251370668.pcd", 0},  // "about 69k"
    {"fast_gicp-velodyne/251371071.pcd", 0},
    {"pcl-kinect-static/frame_20121214T142255.814212.pcd", 640 * 480},
    {"pcl-kinect-static/frame_20121214T142256.068683.pcd", 640 * 480},
    {"pcl-kinect-static/frame_20121214T142256.332395.pcd", 640 * 480},
    {"pcl-objects/car6.pcd", 0},
    {"pcl-objects/lamppost.pcd", 0},
    {"pcl-objects/milk.pcd", 0},
    {"libpointmatcher-car/car_cloud400.csv", 0},  // "about 25k"
    {"libpointmatcher-car/car_cloud401.csv", 0},
};

TEST(RealData, EveryFileReadsWithItsCount) {
    SKIP_WITHOUT_REAL_DATA();
    for (const Expectation& e : kFiles) {
        SCOPED_TRACE(e.path);
        const fs::path p = kRoot / e.path;
        ASSERT_TRUE(fs::exists(p)) << "listed in the README but missing";
        auto cloud = read_cloud(p);
        ASSERT_TRUE(cloud.ok()) << cloud.error().message;
        const std::string ext = p.extension().string();
        std::uint64_t declared = 0;
        if (ext == ".las") {
            declared = las_header_count(slurp(p));
        } else if (ext == ".pcd") {
            declared = pcd_header_points(p);
        } else {
            bool header = false;
            declared = text_rows(p, &header);
        }
        EXPECT_EQ(cloud->size(), declared);
        if (e.readme_count) {
            EXPECT_EQ(cloud->size(), e.readme_count);
        }
    }
}

// Real LAS and text files survive encode -> parse unchanged (positions, fields, metadata).
TEST(RealData, LasAndTextRoundTrip) {
    SKIP_WITHOUT_REAL_DATA();
    for (const Expectation& e : kFiles) {
        const fs::path p = kRoot / e.path;
        const Format format = format_from_path(p);
        if (format != Format::Las && format != Format::Text) continue;
        SCOPED_TRACE(e.path);
        auto cloud = read_cloud(p);
        ASSERT_TRUE(cloud.ok()) << cloud.error().message;
        auto bytes = format == Format::Las ? encode_las(*cloud) : encode_text(*cloud, ',', 9);
        ASSERT_TRUE(bytes.ok()) << bytes.error().message;
        auto back = format == Format::Las ? parse_las(*bytes, "rt") : parse_text(*bytes, "rt");
        ASSERT_TRUE(back.ok()) << back.error().message;
        ASSERT_EQ(back->size(), cloud->size());
        EXPECT_EQ(back->origin, cloud->origin);
        EXPECT_EQ(back->points, cloud->points);
        ASSERT_EQ(back->fields.size(), cloud->fields.size());
        for (std::size_t k = 0; k < cloud->fields.size(); ++k) {
            EXPECT_EQ(back->fields[k].name, cloud->fields[k].name);
            EXPECT_EQ(back->fields[k].bytes, cloud->fields[k].bytes) << cloud->fields[k].name;
        }
        if (format == Format::Las) {
            EXPECT_EQ(back->metadata, cloud->metadata);
        }
    }
}

// Every point-cloud file in the folder is in the table above, so that a new file gets a check.
TEST(RealData, TableCoversTheFolder) {
    SKIP_WITHOUT_REAL_DATA();
    for (const auto& entry : fs::recursive_directory_iterator(kRoot)) {
        if (!entry.is_regular_file()) continue;
        const fs::path rel = fs::relative(entry.path(), kRoot);
        const std::string name = rel.generic_string();
        if (name.rfind("octomap-fr079/", 0) == 0) continue;       // OctoMap reader's task
        if (name == "fast_gicp-velodyne/relative.txt") continue;  // a 4x4 pose, not a cloud
        if (format_from_path(rel) == Format::Unknown) continue;   // licences, READMEs
        if (rel.filename().string().rfind("README", 0) == 0 ||
            rel.filename().string().rfind("LICENSE", 0) == 0)
            continue;
        bool listed = false;
        for (const Expectation& e : kFiles) listed = listed || name == e.path;
        EXPECT_TRUE(listed) << name << " has no count check";
    }
}

TEST(RealData, AutzenTrimKeepsMillimetres) {
    SKIP_WITHOUT_REAL_DATA();
    const fs::path p = kRoot / "pdal-autzen/autzen_trim.las";
    const std::string bytes = slurp(p);
    auto cloud = read_cloud(p);
    ASSERT_TRUE(cloud.ok()) << cloud.error().message;
    ASSERT_EQ(cloud->size(), 110000u);
    // Independent decoding of the header (LAS 1.2, section 2.4) and records (format 3).
    double scale[3], offset[3], max[3], min[3];
    for (int a = 0; a < 3; ++a) {
        scale[a] = at<double>(bytes, 131 + 8 * a);
        offset[a] = at<double>(bytes, 155 + 8 * a);
        max[a] = at<double>(bytes, 179 + 16 * a);
        min[a] = at<double>(bytes, 187 + 16 * a);
    }
    EXPECT_EQ(bytes[104], 3);
    const auto first = at<std::uint32_t>(bytes, 96);
    const auto length = at<std::uint16_t>(bytes, 105);
    // UTM-size coordinates: about 6.36e5 - 6.37e5 east, 8.49e5 north.
    EXPECT_NEAR(cloud->world(0).x(), 6.365e5, 1e3);
    EXPECT_NEAR(cloud->world(0).y(), 8.492e5, 1e3);
    double worst = 0;
    for (std::size_t i = 0; i < cloud->size(); ++i) {
        const Eigen::Vector3d w = cloud->world(i);
        for (int a = 0; a < 3; ++a) {
            const auto raw = at<std::int32_t>(bytes, first + i * length + 4 * a);
            const double exact = raw * scale[a] + offset[a];
            // The reader did the arithmetic in double and rounded to float32 only once.
            ASSERT_EQ(cloud->points[i][a], static_cast<float>(exact - cloud->origin[a]))
                << "point " << i;
            ASSERT_GE(w[a], min[a] - 0.5 * scale[a]);
            ASSERT_LE(w[a], max[a] + 0.5 * scale[a]);
            // world - offset is a whole number of scale steps, up to float32 rounding of the
            // offset from the origin (at most about 600 m here: below 0.1 mm).
            const double steps = (w[a] - offset[a]) / scale[a];
            worst = std::max(worst, std::abs(steps - std::round(steps)) * scale[a]);
        }
    }
    EXPECT_LT(worst, 1e-4);  // metres
    EXPECT_EQ(cloud->field("classification")->size(), 110000u);
}

TEST(RealData, LibpointmatcherCsvColumns) {
    SKIP_WITHOUT_REAL_DATA();
    for (const char* name : {"car_cloud400.csv", "car_cloud401.csv"}) {
        SCOPED_TRACE(name);
        const fs::path p = kRoot / "libpointmatcher-car" / name;
        auto cloud = read_cloud(p);
        ASSERT_TRUE(cloud.ok()) << cloud.error().message;
        bool header = false;
        text_rows(p, &header);
        // The README says "CSV header x,y,z,nx,ny,nz"; car_cloud401.csv actually has no header
        // and three space-separated columns, so the normals are checked where they exist.
        if (header) {
            for (const char* f : {"nx", "ny", "nz"}) EXPECT_NE(cloud->field(f), nullptr) << f;
        } else {
            EXPECT_TRUE(cloud->fields.empty());
        }
    }
    auto with_normals = read_cloud(kRoot / "libpointmatcher-car/car_cloud400.csv");
    ASSERT_TRUE(with_normals.ok());
    ASSERT_NE(with_normals->field("nz"), nullptr);
    const Field& nx = *with_normals->field("nx");
    const Field& ny = *with_normals->field("ny");
    const Field& nz = *with_normals->field("nz");
    // Unit normals, as libpointmatcher writes them.
    for (std::size_t i = 0; i < with_normals->size(); i += 97)
        EXPECT_NEAR(std::hypot(nx.get(i), ny.get(i), nz.get(i)), 1.0, 1e-3) << i;
}

}  // namespace
}  // namespace mapdiff::io
