#include "mapdiff/sim/sensors.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/sim/random.hpp"

namespace mapdiff::sim {

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

Eigen::Vector3f spherical(double azimuth_deg, double elevation_deg) {
    const double a = azimuth_deg * kDeg, e = elevation_deg * kDeg;
    return Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e))
        .cast<float>();
}

int steps(double span_deg, double step_deg) {
    return std::max(1, static_cast<int>(std::floor(span_deg / step_deg + 1e-9)));
}

// Directions of a pinhole camera in its optical frame, one per pixel centre.
void pinhole(Sensor& s, int width, int height, double fx, double fy) {
    s.width = static_cast<std::uint32_t>(width);
    s.height = static_cast<std::uint32_t>(height);
    s.directions.reserve(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
    for (int v = 0; v < height; ++v)
        for (int u = 0; u < width; ++u)
            s.directions.push_back(
                Eigen::Vector3d((u + 0.5 - 0.5 * width) / fx, (v + 0.5 - 0.5 * height) / fy, 1.0)
                    .normalized()
                    .cast<float>());
}

}  // namespace

double range_sigma_m(const RangeNoiseConfig& noise, double r) {
    return noise.sigma_m + noise.sigma_per_m2 * r * r;
}

Sensor make_tls(const TlsConfig& c) {
    Sensor s;
    s.name = "tls";
    s.noise = c.noise;
    const int cols = steps(360.0, c.horizontal_step_deg);
    const int rows = steps(c.vertical_max_deg - c.vertical_min_deg, c.vertical_step_deg) + 1;
    s.width = static_cast<std::uint32_t>(cols);
    s.height = static_cast<std::uint32_t>(rows);
    for (int r = 0; r < rows; ++r)
        for (int col = 0; col < cols; ++col)
            s.directions.push_back(spherical(
                col * c.horizontal_step_deg,
                std::min(c.vertical_max_deg, c.vertical_min_deg + r * c.vertical_step_deg)));
    return s;
}

Expected<LidarModel> lidar_model_from_name(std::string_view name) {
    for (LidarModel m :
         {LidarModel::Vlp16, LidarModel::Hdl32e, LidarModel::Hdl64e, LidarModel::Os1_128})
        if (lidar_model_name(m) == name) return m;
    std::string message = "unknown LiDAR model '";
    message.append(name).append("' (known: vlp16, hdl32e, hdl64e, os1-128)");
    return make_error(std::move(message));
}

std::string_view lidar_model_name(LidarModel model) {
    switch (model) {
        case LidarModel::Vlp16:
            return "vlp16";
        case LidarModel::Hdl32e:
            return "hdl32e";
        case LidarModel::Hdl64e:
            return "hdl64e";
        case LidarModel::Os1_128:
            return "os1-128";
    }
    return "";
}

std::vector<double> beam_elevations_deg(LidarModel model) {
    std::vector<double> e;
    switch (model) {
        case LidarModel::Vlp16:
            for (int i = 0; i < 16; ++i) e.push_back(-15.0 + 2.0 * i);
            break;
        case LidarModel::Hdl32e:
            for (int i = 0; i < 32; ++i) e.push_back(-30.67 + 4.0 / 3.0 * i);
            break;
        case LidarModel::Hdl64e:
            for (int i = 0; i < 32; ++i) e.push_back(2.0 - i / 3.0);
            for (int i = 0; i < 32; ++i) e.push_back(-8.83 - 16.0 / 31.0 * i);
            break;
        case LidarModel::Os1_128:
            for (int i = 0; i < 128; ++i) e.push_back(-22.5 + 45.0 / 127.0 * i);
            break;
    }
    return e;
}

double firing_rate_hz(LidarModel model) {
    switch (model) {
        case LidarModel::Vlp16:
            return 18080.0;  // 0.2 deg at 600 rpm
        case LidarModel::Hdl32e:
            return 21700.0;  // about 0.17 deg at 600 rpm
        case LidarModel::Hdl64e:
            return 20833.0;  // about 0.09 deg at 300 rpm
        case LidarModel::Os1_128:
            return 10240.0;  // 1024 columns at 10 Hz
    }
    return 18080.0;
}

SpinningLidarConfig spinning_lidar(LidarModel model) {
    SpinningLidarConfig c;
    c.model = model;
    // Data-sheet accuracies read as about two standard deviations.
    RangeNoiseConfig& n = c.noise;
    n.dropout_probability = 0.01;
    n.max_incidence_deg = 86.0;
    n.edge_jump_m = 0.3;
    n.edge_probability = 0.2;
    switch (model) {
        case LidarModel::Vlp16:
            n.min_range_m = 0.5, n.max_range_m = 100.0, n.sigma_m = 0.015;
            break;
        case LidarModel::Hdl32e:
            n.min_range_m = 1.0, n.max_range_m = 100.0, n.sigma_m = 0.01;
            break;
        case LidarModel::Hdl64e:
            n.min_range_m = 0.9, n.max_range_m = 120.0, n.sigma_m = 0.01;
            break;
        case LidarModel::Os1_128:
            n.min_range_m = 0.3, n.max_range_m = 120.0, n.sigma_m = 0.015;
            break;
    }
    return c;
}

Sensor make_spinning_lidar(const SpinningLidarConfig& c) {
    Sensor s;
    s.name = std::string(lidar_model_name(c.model));
    s.noise = c.noise;
    const std::vector<double> beams = beam_elevations_deg(c.model);
    const int cols =
        std::max(1, static_cast<int>(std::lround(firing_rate_hz(c.model) * 60.0 / c.rpm)));
    s.width = static_cast<std::uint32_t>(cols);
    s.height = static_cast<std::uint32_t>(beams.size());
    // Rows from the lowest beam up, the usual ring order.
    for (double e : beams)
        for (int col = 0; col < cols; ++col)
            s.directions.push_back(spherical(360.0 * col / cols, e));
    return s;
}

LineScannerConfig lms200() {
    LineScannerConfig c;
    c.model = "lms200";
    c.fov_deg = 180.0;
    c.step_deg = 0.5;
    c.scan_rate_hz = 37.5;
    c.noise = {0.1, 80.0, 0.01, 0.0, false, 0.002, 87.0, 0.2, 0.5};
    return c;
}

LineScannerConfig utm30lx() {
    LineScannerConfig c;
    c.model = "utm30lx";
    c.fov_deg = 270.0;
    c.step_deg = 0.25;
    c.scan_rate_hz = 40.0;
    c.noise = {0.1, 30.0, 0.01, 0.0, false, 0.002, 87.0, 0.1, 0.5};
    return c;
}

Sensor make_line_scanner(const LineScannerConfig& c) {
    Sensor s;
    s.name = c.model;
    s.noise = c.noise;
    const int beams = steps(c.fov_deg, c.step_deg) + 1;
    const int lines = std::max(1, static_cast<int>(std::lround(c.scan_rate_hz * c.sweep_period_s)));
    s.width = static_cast<std::uint32_t>(beams);
    s.height = static_cast<std::uint32_t>(lines);
    for (int l = 0; l < lines; ++l) {
        const double sweep =
            c.sweep_min_deg + (c.sweep_max_deg - c.sweep_min_deg) * l / std::max(1, lines - 1);
        for (int b = 0; b < beams; ++b) {
            const double a = -0.5 * c.fov_deg + b * c.step_deg;
            if (c.sweep == SweepMode::Tilt)
                s.directions.push_back((
                    Eigen::AngleAxisf(static_cast<float>(sweep * kDeg), -Eigen::Vector3f::UnitY()) *
                    spherical(a, 0.0)));
            else if (c.sweep == SweepMode::Rotate)
                s.directions.push_back(
                    Eigen::AngleAxisf(static_cast<float>(sweep * kDeg), Eigen::Vector3f::UnitZ()) *
                    spherical(0.0, a));
            else  // Spin: beam angle from the zenith towards +x, the blind sector downwards
                s.directions.push_back(
                    Eigen::AngleAxisf(static_cast<float>(sweep * kDeg), Eigen::Vector3f::UnitZ()) *
                    spherical(0.0, 90.0 - a));
        }
    }
    return s;
}

Sensor make_depth_camera(const DepthCameraConfig& c) {
    Sensor s;
    s.name = "kinect_v2";
    s.noise = c.noise;
    s.organized = true;
    const double fx = 0.5 * c.width / std::tan(0.5 * c.horizontal_fov_deg * kDeg);
    const double fy = 0.5 * c.height / std::tan(0.5 * c.vertical_fov_deg * kDeg);
    pinhole(s, c.width, c.height, fx, fy);
    return s;
}

double stereo_focal_px(const StereoCameraConfig& c) {
    return 0.5 * c.width / std::tan(0.5 * c.horizontal_fov_deg * kDeg);
}

Sensor make_stereo_camera(const StereoCameraConfig& c) {
    Sensor s;
    s.name = "stereo";
    s.organized = true;
    const double f = stereo_focal_px(c);
    RangeNoiseConfig& n = s.noise;
    n.min_range_m = f * c.baseline_m / (0.5 * c.width);  // disparity up to half the image
    n.max_range_m = std::min(c.max_range_m, f * c.baseline_m / c.min_disparity_px);
    n.sigma_m = 0.0;
    n.sigma_per_m2 = c.disparity_sigma_px / (f * c.baseline_m);
    n.noise_on_depth = true;
    n.dropout_probability = c.dropout_probability;
    n.max_incidence_deg = c.max_incidence_deg;
    n.edge_jump_m = c.edge_jump_m;
    n.edge_probability = c.edge_probability;
    n.edge_effect = EdgeEffect::Fattening;
    n.noise_window_px = c.match_window_px;
    s.stereo_partner_m = Eigen::Vector3f(static_cast<float>(c.baseline_m), 0.0f, 0.0f);
    pinhole(s, c.width, c.height, f, f);
    return s;
}

// ---- scanning ---------------------------------------------------------------------------------

namespace {

struct TrueReturn {
    float range_m = std::numeric_limits<float>::quiet_NaN();  // NaN: nothing within limits
    std::int32_t object_id = -1;
    bool ground = false;
    Eigen::Vector3f normal = Eigen::Vector3f::Zero();  // sensor frame
};

// The first pass: exact ranges, with returns the sensor cannot see removed (out of range, too
// grazing, hidden from the stereo partner).
// `poses`: one for the whole scan, or one per row.
std::vector<TrueReturn> cast_all(const RayCaster& caster,
                                 const Sensor& sensor,
                                 const std::vector<Eigen::Isometry3f>& poses,
                                 int threads) {
    std::vector<TrueReturn> out(sensor.directions.size());
    const float cos_max = static_cast<float>(std::cos(sensor.noise.max_incidence_deg * kDeg));
    // Casting to a little beyond max range lets noise carry a return over the limit either way.
    const float reach = static_cast<float>(sensor.noise.max_range_m * 1.05 + 0.5);
    const std::size_t width = std::max<std::size_t>(1, sensor.width);
    parallel_for_chunks(out.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
            const Eigen::Isometry3f& pose = poses.size() == 1 ? poses[0] : poses[i / width];
            const Eigen::Vector3f origin = pose.translation();
            const Eigen::Matrix3f rot = pose.linear();
            std::optional<Eigen::Vector3f> partner;
            if (sensor.stereo_partner_m) partner = pose * *sensor.stereo_partner_m;
            const Eigen::Vector3f d = rot * sensor.directions[i];
            const Hit h = caster.cast(origin, d, reach);
            if (!h.hit() || -h.normal.dot(d) < cos_max) continue;
            if (partner && !caster.visible(*partner, origin + h.range_m * d, 1e-3f)) continue;
            out[i] = {h.range_m, h.object_id, h.ground, rot.transpose() * h.normal};
        }
    });
    return out;
}

// The neighbour (right, left, below, above) whose range differs most beyond the jump, or -1;
// with `needs_step`, neighbours on the plane of this return are skipped.
std::int64_t edge_neighbour(
    const std::vector<TrueReturn>& r, const Sensor& s, std::size_t i, float jump, bool needs_step) {
    const std::size_t w = s.width, h = s.height, x = i % w, y = i / w;
    std::int64_t best = -1;
    float best_gap = jump;
    const Eigen::Vector3f pi = r[i].range_m * s.directions[i];
    auto consider = [&](bool exists, std::size_t j) {
        if (!exists || std::isnan(r[j].range_m)) return;
        if (needs_step && std::abs(r[i].normal.dot(r[j].range_m * s.directions[j] - pi)) <= jump)
            return;
        const float gap = std::abs(r[j].range_m - r[i].range_m);
        if (gap > best_gap) best_gap = gap, best = static_cast<std::int64_t>(j);
    };
    consider(x + 1 < w, i + 1);
    consider(x > 0, i - 1);
    consider(y + 1 < h, i + w);
    consider(y > 0, i - w);
    return best;
}

// Unit-variance noise per pixel, correlated over a w x w window: independent standard normals
// (one stream per pixel, apart from the ray's own) summed over the window and divided by the
// square root of the terms summed, so it stays unit variance at the image border too.
std::vector<double> window_noise(std::size_t width, std::size_t height, int w, std::uint64_t seed) {
    const std::size_t count = width * height;
    std::vector<double> white(count), rows(count), out(count);
    for (std::size_t i = 0; i < count; ++i) white[i] = Rng(stream_seed(seed, i, 0x5e1f)).normal();
    const auto r = static_cast<std::ptrdiff_t>(w / 2);
    const auto W = static_cast<std::ptrdiff_t>(width), H = static_cast<std::ptrdiff_t>(height);
    for (std::ptrdiff_t y = 0; y < H; ++y)
        for (std::ptrdiff_t x = 0; x < W; ++x) {
            double sum = 0;
            for (std::ptrdiff_t k = std::max<std::ptrdiff_t>(0, x - r); k <= std::min(W - 1, x + r);
                 ++k)
                sum += white[static_cast<std::size_t>(y * W + k)];
            rows[static_cast<std::size_t>(y * W + x)] = sum;
        }
    for (std::ptrdiff_t y = 0; y < H; ++y)
        for (std::ptrdiff_t x = 0; x < W; ++x) {
            double sum = 0;
            for (std::ptrdiff_t k = std::max<std::ptrdiff_t>(0, y - r); k <= std::min(H - 1, y + r);
                 ++k)
                sum += rows[static_cast<std::size_t>(k * W + x)];
            const auto nx = std::min(W - 1, x + r) - std::max<std::ptrdiff_t>(0, x - r) + 1;
            const auto ny = std::min(H - 1, y + r) - std::max<std::ptrdiff_t>(0, y - r) + 1;
            out[static_cast<std::size_t>(y * W + x)] =
                sum / std::sqrt(static_cast<double>(nx * ny));
        }
    return out;
}

}  // namespace

namespace {

PointCloud scan_from(const RayCaster& caster,
                     const Sensor& sensor,
                     const std::vector<Eigen::Isometry3f>& poses,
                     std::uint64_t seed,
                     int threads) {
    const std::vector<TrueReturn> truth = cast_all(caster, sensor, poses, threads);
    const RangeNoiseConfig& n = sensor.noise;
    const std::size_t count = truth.size();
    constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
    std::vector<Eigen::Vector3f> points(count, Eigen::Vector3f::Constant(kNaN));
    std::vector<std::int32_t> ids(count, -1);
    std::vector<std::uint8_t> ground(count, 0);
    std::vector<std::uint8_t> edge(count, 0);
    const bool has_edges = n.edge_jump_m > 0 && n.edge_probability > 0;
    const bool windowed = sensor.organized && n.noise_window_px > 1;
    const std::vector<double> unit_noise =
        windowed ? window_noise(sensor.width, sensor.height, n.noise_window_px, seed)
                 : std::vector<double>{};
    parallel_for_chunks(count, threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
            if (std::isnan(truth[i].range_m)) continue;
            Rng rng(stream_seed(seed, i));
            if (rng.bernoulli(n.dropout_probability)) continue;
            double range = truth[i].range_m;
            std::int32_t id = truth[i].object_id;
            bool on_ground = truth[i].ground;
            const Eigen::Vector3f& d = sensor.directions[i];
            // Edge effects before noise: a mixed or fattened pixel is labelled with the surface
            // its range ends up nearer to.
            const std::int64_t j =
                n.edge_jump_m > 0
                    ? edge_neighbour(truth, sensor, i, static_cast<float>(n.edge_jump_m),
                                     n.edge_needs_step)
                    : -1;
            const bool at_edge = j >= 0 && rng.bernoulli(n.edge_probability);
            const double u = rng.uniform();
            if (at_edge) {
                const double rj = truth[static_cast<std::size_t>(j)].range_m;
                const double mixed = n.edge_effect == EdgeEffect::Mixed ? range + u * (rj - range)
                                     : rj < range                       ? rj
                                                                        : range;
                if (std::abs(mixed - rj) < std::abs(mixed - range)) {
                    id = truth[static_cast<std::size_t>(j)].object_id;
                    on_ground = truth[static_cast<std::size_t>(j)].ground;
                }
                range = mixed;
            }
            // Depth noise acts along the optical axis: a depth error dz moves the point along
            // its ray by dz / cos(angle to the axis).
            const double axis = n.noise_on_depth ? static_cast<double>(d.z()) : 1.0;
            const double depth = range * axis;
            const double sigma = range_sigma_m(n, depth);
            range += (windowed ? sigma * unit_noise[i] : rng.normal(sigma)) / axis;
            if (range < n.min_range_m || range > n.max_range_m) continue;
            points[i] = static_cast<float>(range) * d;
            ids[i] = id;
            ground[i] = on_ground ? 1 : 0;
            edge[i] = at_edge ? 1 : 0;
        }
    });
    PointCloud cloud;
    if (sensor.organized) {
        cloud.points = std::move(points);
        cloud.width = sensor.width;
        cloud.height = sensor.height;
        Field& f = cloud.add_field("object_id", ScalarType::Int32);
        std::copy(ids.begin(), ids.end(), f.as<std::int32_t>().begin());
        if (caster.has_ground()) {
            Field& g = cloud.add_field("ground", ScalarType::UInt8);
            std::copy(ground.begin(), ground.end(), g.as<std::uint8_t>().begin());
        }
        if (has_edges) {
            Field& e = cloud.add_field("edge", ScalarType::UInt8);
            std::copy(edge.begin(), edge.end(), e.as<std::uint8_t>().begin());
        }
        return cloud;
    }
    std::vector<std::size_t> kept;
    for (std::size_t i = 0; i < count; ++i)
        if (ids[i] >= 0) kept.push_back(i);
    cloud.points.reserve(kept.size());
    for (std::size_t i : kept) cloud.points.push_back(points[i]);
    cloud.width = static_cast<std::uint32_t>(kept.size());
    Field& f = cloud.add_field("object_id", ScalarType::Int32);
    auto out = f.as<std::int32_t>();
    for (std::size_t k = 0; k < kept.size(); ++k) out[k] = ids[kept[k]];
    if (caster.has_ground()) {
        auto g = cloud.add_field("ground", ScalarType::UInt8).as<std::uint8_t>();
        for (std::size_t k = 0; k < kept.size(); ++k) g[k] = ground[kept[k]];
    }
    if (has_edges) {
        auto e = cloud.add_field("edge", ScalarType::UInt8).as<std::uint8_t>();
        for (std::size_t k = 0; k < kept.size(); ++k) e[k] = edge[kept[k]];
    }
    return cloud;
}

}  // namespace

PointCloud simulate_scan(const RayCaster& caster,
                         const Sensor& sensor,
                         const Eigen::Isometry3d& pose,
                         std::uint64_t seed,
                         int threads) {
    return scan_from(caster, sensor, {pose.cast<float>()}, seed, threads);
}

PointCloud simulate_moving_scan(const RayCaster& caster,
                                const Sensor& sensor,
                                const Eigen::Isometry3d& start,
                                const Eigen::Isometry3d& end,
                                std::uint64_t seed,
                                int threads) {
    const std::size_t rows = std::max<std::uint32_t>(1, sensor.height);
    const Eigen::Quaterniond q0(start.linear()), q1(end.linear());
    std::vector<Eigen::Isometry3f> poses;
    for (std::size_t r = 0; r < rows; ++r) {
        const double t = rows > 1 ? static_cast<double>(r) / static_cast<double>(rows - 1) : 0.0;
        Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
        p.linear() = q0.slerp(t, q1).toRotationMatrix();
        p.translation() = (1.0 - t) * start.translation() + t * end.translation();
        poses.push_back(p.cast<float>());
    }
    return scan_from(caster, sensor, poses, seed, threads);
}

}  // namespace mapdiff::sim
