#include "mapdiff/core/transform.hpp"

namespace mapdiff {

Eigen::Isometry3d pose_from_xyz_quat(double x, double y, double z, double qx, double qy,
                                     double qz, double qw) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
    pose.translation() = Eigen::Vector3d(x, y, z);
    return pose;
}

PointCloud transform_to_origin(const PointCloud& cloud, const Eigen::Isometry3d& pose,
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

}  // namespace mapdiff
