#include "scan_input.hpp"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "common.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/trajectory_io.hpp"
#include "mapdiff/io/trajectory_lookup.hpp"
#if MAPDIFF_WITH_ROS
#include "bag_reader.hpp"
#endif

namespace mapdiff::cli {

namespace fs = std::filesystem;

namespace {

// A folder: its files with a point-cloud extension, sorted by name. Otherwise a text file with
// one path per line ('#' comments), relative paths taken from the list file's folder.
std::vector<fs::path> list_scans(const fs::path& where) {
    std::vector<fs::path> scans;
    std::error_code ec;
    if (fs::is_directory(where, ec)) {
        for (const auto& entry : fs::directory_iterator(where, ec))
            if (entry.is_regular_file() &&
                io::format_from_path(entry.path()) != io::Format::Unknown)
                scans.push_back(entry.path());
        std::sort(scans.begin(), scans.end());
        if (scans.empty()) throw Failure(where.string() + ": no point-cloud files in the folder");
        return scans;
    }
    auto text = io::read_file(where);
    if (!text) throw Failure(text.error().message);
    std::size_t at = 0;
    while (at < text->size()) {
        std::size_t end = std::min(text->find('\n', at), text->size());
        std::string line = text->substr(at, end - at);
        at = end + 1;
        line.erase(0, line.find_first_not_of(" \t"));
        line.erase(line.find_last_not_of(" \t\r") + 1);
        if (line.empty() || line[0] == '#') continue;
        fs::path p(line);
        scans.push_back(p.is_absolute() ? p : where.parent_path() / p);
    }
    if (scans.empty()) throw Failure(where.string() + ": the scan list names no files");
    return scans;
}

// KITTI .bin holds only x y z intensity, so annotated scans from it are written as PLY.
std::string output_extension(const fs::path& scan) {
    return io::format_from_path(scan) == io::Format::KittiBin ? ".ply" : scan.extension().string();
}

std::vector<io::StampedPose> read_poses(const std::string& file) {
    auto poses = io::read_trajectory(file);
    if (!poses) throw Failure(poses.error().message);
    return std::move(poses).value();
}

}  // namespace

ScanInput file_scan_input(const std::string& scans_arg, const std::string& poses_file) {
    const std::vector<fs::path> scans = list_scans(scans_arg);
    const std::vector<io::StampedPose> poses = read_poses(poses_file);
    if (poses.size() != scans.size())
        throw Failure(poses_file + ": " + std::to_string(poses.size()) + " poses for " +
                      std::to_string(scans.size()) + " scans in " + scans_arg);
    ScanInput in;
    for (std::size_t i = 0; i < scans.size(); ++i) {
        in.labels.push_back(scans[i].string());
        in.extensions.push_back(output_extension(scans[i]));
        in.poses.push_back(poses[i].pose);
        in.stamps.emplace_back();
    }
    in.load = [scans](std::size_t i) { return load_cloud(scans[i]); };
    in.scans_source = scans_arg;
    in.poses_source = poses_file;
    return in;
}

#if MAPDIFF_WITH_ROS

namespace {

// A KITTI file has no stamps (parse_trajectory numbers its lines): its poses go to the scans in
// order. The format is the first pose line's column count, as parse_trajectory decides it.
bool is_kitti_file(const std::string& file) {
    auto text = io::read_file(file);
    if (!text) throw Failure(text.error().message);
    std::size_t at = 0;
    while (at < text->size()) {
        const std::size_t end = std::min(text->find('\n', at), text->size());
        const std::string line = text->substr(at, end - at);
        at = end + 1;
        const std::size_t first = line.find_first_not_of(" \t\r");
        if (first == std::string::npos || line[first] == '#') continue;
        std::size_t columns = 0;
        for (std::size_t k = first; k < line.size();) {
            k = line.find_first_not_of(" \t\r", k);
            if (k == std::string::npos) break;
            ++columns;
            k = line.find_first_of(" \t\r", k);
        }
        return columns == 12;
    }
    return false;
}

std::vector<Eigen::Isometry3d> match_poses(const BagInputOptions& o,
                                           const std::vector<double>& stamps) {
    io::PoseLookupConfig lookup;
    lookup.tolerance_s = o.pose_tolerance_s;
    if (std::string p = io::validate(lookup); !p.empty()) throw Failure("--pose-tolerance: " + p);
    std::string source;
    std::vector<io::StampedPose> poses;
    if (!o.pose_topic.empty()) {
        auto read = ros1::read_bag_poses(o.bag, o.pose_topic);
        if (!read) throw Failure(read.error().message);
        poses = std::move(read).value();
        source = o.bag + " " + o.pose_topic;
    } else {
        poses = read_poses(o.poses_file);
        source = o.poses_file;
        if (is_kitti_file(o.poses_file)) {
            if (poses.size() != stamps.size())
                throw Failure(o.poses_file + ": " + std::to_string(poses.size()) +
                              " KITTI poses (no stamps, taken in order) for " +
                              std::to_string(stamps.size()) + " scans on " + o.topic);
            std::vector<Eigen::Isometry3d> out;
            for (const auto& p : poses) out.push_back(p.pose);
            return out;
        }
    }
    const std::vector<io::StampedPose> sorted = io::sorted_by_time(std::move(poses));
    std::vector<Eigen::Isometry3d> out;
    for (std::size_t i = 0; i < stamps.size(); ++i) {
        auto pose = io::pose_at_time(sorted, stamps[i], lookup);
        if (!pose) {
            char stamp[32];
            std::snprintf(stamp, sizeof stamp, "%.6f", stamps[i]);
            throw Failure(source + ": scan " + std::to_string(i) + " of " + o.topic + " (stamp " +
                          stamp + " s): " + pose.error().message);
        }
        out.push_back(*pose);
    }
    return out;
}

}  // namespace

ScanInput bag_scan_input(const BagInputOptions& o) {
    auto opened = ros1::BagClouds::open(o.bag, o.topic);
    if (!opened) throw Failure(opened.error().message);
    auto clouds = std::make_shared<ros1::BagClouds>(std::move(opened).value());
    ScanInput in;
    in.poses = match_poses(o, clouds->stamps());
    for (std::size_t i = 0; i < clouds->size(); ++i) {
        in.labels.push_back(o.bag + " " + o.topic + " #" + std::to_string(i));
        in.extensions.push_back(".ply");  // binary PLY keeps every field of a PointCloud2
        in.stamps.emplace_back(clouds->stamps()[i]);
    }
    in.load = [clouds](std::size_t i) {
        auto cloud = clouds->cloud(i);
        if (!cloud) throw Failure(cloud.error().message);
        return std::move(cloud).value();
    };
    in.scans_source = o.bag + " " + o.topic;
    in.poses_source = o.pose_topic.empty() ? o.poses_file : o.bag + " " + o.pose_topic;
    return in;
}

void require_bag_support(const std::string&) {}

#else

void require_bag_support(const std::string& bag) {
    throw Failure("--bag " + bag +
                  ": this mapdiff was built without ROS (install Debian's ROS 1 packages, see "
                  "scripts/setup.sh, and configure with -DMAPDIFF_BUILD_ROS=ON)");
}

ScanInput bag_scan_input(const BagInputOptions& o) {
    require_bag_support(o.bag);
    return {};
}

#endif

}  // namespace mapdiff::cli
