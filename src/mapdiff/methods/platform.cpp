#include "mapdiff/methods/platform.hpp"

#include "mapdiff/core/veil.hpp"

namespace mapdiff {

const std::vector<Param<PlatformCrop>>& platform_crop_params() {
    static const std::vector<Param<PlatformCrop>> table{
        {"min_range_m", &PlatformCrop::min_range_m, "m",
         "returns closer than this to their own cloud's sensor (the scan's pose, the reference's "
         "reference_origin or viewpoint) are the scanner's platform: left out, never changes; "
         "0: only those at the sensor (no return)"},
        {"reference_origin", &PlatformCrop::reference_origin, "m",
         "'x y z': where a one-scan reference was taken (for min_range_m; else its viewpoint)"},
    };
    return table;
}

std::string validate(const PlatformCrop& crop) {
    if (!(crop.min_range_m >= 0)) return "min_range_m must be >= 0";
    if (!crop.reference_origin.empty() && !parse_position(crop.reference_origin))
        return "reference_origin must be three numbers 'x y z'";
    return {};
}

std::optional<Eigen::Vector3f> reference_sensor(const PointCloud& reference,
                                                const std::string& reference_origin) {
    if (auto given = parse_position(reference_origin))
        return Eigen::Vector3f((*given - reference.origin).cast<float>());
    if (reference.sensor_pose) return sensor_position(reference);
    return std::nullopt;
}

std::vector<std::uint8_t> platform_points(const std::vector<Eigen::Vector3f>& points,
                                          const std::optional<Eigen::Vector3f>& sensor,
                                          double min_range_m) {
    if (!sensor) return {};
    std::vector<std::uint8_t> near = near_sensor(points, *sensor, min_range_m);
    for (std::uint8_t f : near)
        if (f) return near;
    return {};
}

Platform reference_platform(const PointCloud& reference, const PlatformCrop& crop) {
    Platform p;
    p.sensor = reference_sensor(reference, crop.reference_origin);
    p.points = platform_points(reference.points, p.sensor, crop.min_range_m);
    return p;
}

Platform scan_platform(const PointCloud& scan, const PlatformCrop& crop) {
    Platform p;
    if (scan.sensor_pose) p.sensor = sensor_position(scan);
    p.points = platform_points(scan.points, p.sensor, crop.min_range_m);
    return p;
}

PointCloud without_platform(const PointCloud& cloud, const std::vector<std::uint8_t>& flagged) {
    PointCloud out = cloud;
    out.points = without_flagged(cloud.points, flagged);
    return out;
}

namespace {

std::vector<std::uint8_t> near_either(const std::vector<Eigen::Vector3f>& points,
                                      const std::optional<Eigen::Vector3f>& a,
                                      const std::optional<Eigen::Vector3f>& b,
                                      double min_range_m) {
    std::vector<std::uint8_t> near = platform_points(points, a, min_range_m);
    const std::vector<std::uint8_t> other = platform_points(points, b, min_range_m);
    if (near.empty()) return other;
    for (std::size_t i = 0; i < other.size(); ++i) near[i] |= other[i];
    return near;
}

}  // namespace

void clear_platform(ChangeResult& result,
                    const Platform& scan,
                    const Platform& reference,
                    double min_range_m) {
    const std::vector<std::uint8_t> output_flags =
        result.output_points
            ? near_either(result.output_points->points, scan.sensor, reference.sensor, min_range_m)
            : std::vector<std::uint8_t>{};
    const auto& scan_flags = result.output_points ? output_flags : scan.points;
    for (std::size_t i = 0; i < scan_flags.size() && i < result.scan_change.size(); ++i)
        if (scan_flags[i]) {
            result.scan_change[i] = 0;
            result.scan_score[i] = 0;
        }

    const std::vector<std::uint8_t> voxel_flags =
        result.reference_points.empty()
            ? std::vector<std::uint8_t>{}
            : platform_points(result.reference_points, reference.sensor, min_range_m);
    const auto& reference_flags = result.reference_points.empty() ? reference.points : voxel_flags;
    for (std::size_t j = 0; j < reference_flags.size() && j < result.reference_change.size(); ++j)
        if (reference_flags[j]) {
            result.reference_change[j] = 0;
            result.reference_score[j] = 0;
            result.reference_observed[j] = 0;
        }
}

}  // namespace mapdiff
