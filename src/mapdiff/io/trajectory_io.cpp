#include "mapdiff/io/trajectory_io.hpp"

#include <charconv>
#include <cmath>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/pose_io.hpp"

namespace mapdiff::io {

namespace {

// The whitespace-separated numbers of one line; false at the first token that is not a finite
// number (from_chars: no locale, no exceptions).
bool split_numbers(std::string_view line, std::vector<double>& out) {
    out.clear();
    std::size_t i = 0;
    while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
        if (i == line.size()) break;
        std::size_t end = i;
        while (end < line.size() && line[end] != ' ' && line[end] != '\t' && line[end] != '\r')
            ++end;
        const char* first = line.data() + i;
        if (*first == '+') ++first;  // from_chars takes no leading '+'
        double v = 0;
        const auto [ptr, ec] = std::from_chars(first, line.data() + end, v);
        if (ec != std::errc() || ptr != line.data() + end || !std::isfinite(v)) return false;
        out.push_back(v);
        i = end;
    }
    return true;
}

Expected<Eigen::Isometry3d> tum_pose(const std::vector<double>& v) {
    return pose_from_unit_quaternion(v[1], v[2], v[3], v[4], v[5], v[6], v[7]);
}

Expected<Eigen::Isometry3d> kitti_pose(const std::vector<double>& v) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) pose.linear()(r, c) = v[static_cast<std::size_t>(4 * r + c)];
        pose.translation()(r) = v[static_cast<std::size_t>(4 * r + 3)];
    }
    const Eigen::Matrix3d rot = pose.linear();
    if ((rot * rot.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 ||
        rot.determinant() < 0)
        return make_error("the 3x3 rotation block is not a rotation");
    return pose;
}

std::string_view next_line(std::string_view text, std::size_t& at) {
    const std::size_t end = std::min(text.find('\n', at), text.size());
    std::string_view line = text.substr(at, end - at);
    at = end + 1;
    return line;
}

bool skipped(std::string_view line) {
    const std::size_t first = line.find_first_not_of(" \t\r");
    return first == std::string_view::npos || line[first] == '#';
}

}  // namespace

Expected<std::vector<StampedPose>> parse_trajectory(std::string_view text,
                                                    const std::string& name) {
    std::vector<StampedPose> poses;
    std::vector<double> v;
    std::size_t columns = 0;  // of the first pose line: 8 (TUM) or 12 (KITTI)
    std::size_t at = 0;
    for (std::size_t line_no = 1; at <= text.size() && !text.empty(); ++line_no) {
        const std::string_view line = next_line(text, at);
        if (skipped(line)) continue;
        std::string where(name);
        where.append(":").append(std::to_string(line_no)).append(": ");
        if (!split_numbers(line, v)) return make_error(where + "not a list of finite numbers");
        if (columns == 0) {
            if (v.size() != 8 && v.size() != 12)
                return make_error(where +
                                  "expected 8 numbers (TUM: t x y z qx qy qz qw) or 12 "
                                  "(KITTI: 3x4 matrix), got " +
                                  std::to_string(v.size()));
            columns = v.size();
        } else if (v.size() != columns) {
            return make_error(where + "expected " + std::to_string(columns) +
                              " numbers like the first pose line, got " + std::to_string(v.size()));
        }
        auto pose = columns == 8 ? tum_pose(v) : kitti_pose(v);
        if (!pose) return make_error(where + pose.error().message);
        const double time = columns == 8 ? v[0] : static_cast<double>(poses.size());
        poses.push_back({time, *pose});
    }
    if (poses.empty()) return make_error(name + ": no poses in the file");
    return poses;
}

Expected<std::vector<StampedPose>> read_trajectory(const std::filesystem::path& path) {
    auto text = read_file(path);
    if (!text) return text.error();
    return parse_trajectory(*text, path.string());
}

}  // namespace mapdiff::io
