#include "mapdiff/io/pose_io.hpp"

#include <cmath>
#include <sstream>
#include <vector>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::io {

namespace {

std::vector<double> numbers_in(const std::string& text, bool& all_numbers) {
    std::vector<double> values;
    std::istringstream in(text);
    std::string token;
    all_numbers = true;
    while (in >> token) {
        std::size_t used = 0;
        try {
            values.push_back(std::stod(token, &used));
        } catch (...) {
            used = 0;
        }
        if (used != token.size() || !std::isfinite(values.back())) {
            all_numbers = false;
            break;
        }
    }
    return values;
}

Expected<Eigen::Isometry3d> from_values(const std::vector<double>& v, const std::string& what) {
    if (v.size() == 7) {
        auto pose = pose_from_unit_quaternion(v[0], v[1], v[2], v[3], v[4], v[5], v[6]);
        if (!pose) return make_error(what + ": " + pose.error().message);
        return pose;
    }
    if (v.size() == 16 || v.size() == 12) {
        Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
        for (std::size_t i = 0; i < v.size(); ++i) m(static_cast<int>(i / 4), i % 4) = v[i];
        const Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
        if ((r * r.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-4 || r.determinant() < 0)
            return make_error(what + ": the 3x3 rotation block is not a rotation");
        if (v.size() == 16 && (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-9)
            return make_error(what + ": the last row of the 4x4 matrix must be 0 0 0 1");
        Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
        pose.linear() = r;
        pose.translation() = m.topRightCorner<3, 1>();
        return pose;
    }
    return make_error(what + ": expected 7 numbers (x y z qx qy qz qw) or a 4x4 matrix, got " +
                      std::to_string(v.size()) + " numbers");
}

}  // namespace

Expected<Eigen::Isometry3d> pose_from_unit_quaternion(
    double x, double y, double z, double qx, double qy, double qz, double qw) {
    const double qn = std::sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
    if (std::abs(qn - 1.0) > 1e-3)
        return make_error("quaternion is not unit length (norm " + std::to_string(qn) + ")");
    return pose_from_xyz_quat(x, y, z, qx, qy, qz, qw);
}

Expected<Eigen::Isometry3d> pose_from_values(std::span<const double> values,
                                             const std::string& what) {
    for (double v : values)
        if (!std::isfinite(v)) return make_error(what + ": pose holds a non-finite number");
    return from_values(std::vector<double>(values.begin(), values.end()), what);
}

Expected<Eigen::Isometry3d> parse_pose(const std::string& text_or_path) {
    bool all_numbers = false;
    std::vector<double> inline_values = numbers_in(text_or_path, all_numbers);
    if (all_numbers && !inline_values.empty())
        return from_values(inline_values, "pose '" + text_or_path + "'");
    auto text = read_file(text_or_path);
    if (!text) return text.error();
    std::vector<double> values = numbers_in(*text, all_numbers);
    if (!all_numbers) return make_error(text_or_path + ": pose file holds something not a number");
    return from_values(values, text_or_path);
}

}  // namespace mapdiff::io
