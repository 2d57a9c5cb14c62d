#include "mapdiff/core/transform.hpp"

namespace mapdiff {

Eigen::Isometry3d pose_from_xyz_quat(
    double x, double y, double z, double qx, double qy, double qz, double qw) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    pose.translation() = Eigen::Vector3d(x, y, z);
    return pose;
}

PointCloud transform_to_origin(const PointCloud& cloud,
                               const Eigen::Isometry3d& pose,
                               const Eigen::Vector3d& new_origin) {
    PointCloud out = cloud;
    out.origin = new_origin;
    // world' - new_origin = R (origin + p) + t - new_origin = R p + (R origin + t - new_origin)
    const Eigen::Matrix3d rotation = pose.linear();
    const Eigen::Vector3d shift = pose * cloud.origin - new_origin;
    for (auto& p : out.points)
        if (is_finite(p)) p = (rotation * p.cast<double>() + shift).cast<float>();
    if (cloud.sensor_pose) out.sensor_pose = pose * *cloud.sensor_pose;
    return out;
}

PointCloud concatenate(std::span<const PointCloud> clouds, std::vector<std::string>* dropped) {
    PointCloud out;
    if (clouds.empty()) return out;
    out.origin = clouds.front().origin;
    for (const Field& f : clouds.front().fields) {
        bool everywhere = true;
        for (const PointCloud& c : clouds) {
            const Field* g = c.field(f.name);
            everywhere = everywhere && g && g->type == f.type;
        }
        if (everywhere)
            out.fields.emplace_back(f.name, f.type, 0);
        else if (dropped)
            dropped->push_back(f.name);
    }
    for (const PointCloud& c : clouds) {
        const PointCloud moved = transform_to_origin(c, Eigen::Isometry3d::Identity(), out.origin);
        out.points.insert(out.points.end(), moved.points.begin(), moved.points.end());
        for (Field& f : out.fields) {
            const Field* g = c.field(f.name);
            f.bytes.insert(f.bytes.end(), g->bytes.begin(), g->bytes.end());
        }
    }
    out.width = static_cast<std::uint32_t>(out.points.size());
    return out;
}

}  // namespace mapdiff
