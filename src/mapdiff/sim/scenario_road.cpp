// The road of Katsura et al. 2019 (Sec. VI-B): a 30 x 10 m road mapped by a FARO Focus3D from
// three positions; four boxes (40x40x40, 40x40x80, 80x15x60, 40x40x20 cm) placed on it; a robot
// with a stereo camera (an RGB-D camera fails in sunlight) drives 30 m straight and captures
// 430 range images.

#include <algorithm>
#include <cmath>
#include <numbers>

#include "mapdiff/sim/random.hpp"
#include "mapdiff/sim/scenario_plan.hpp"

namespace mapdiff::sim::detail {

namespace {

struct RoadConfig : CommonConfig {
    int stations = 3;
    double tls_step_deg = 0.3;
    double drive_m = 30.0;
    int default_frames = 430;
    double camera_height_m = 0.9;
    double camera_pitch_deg = 12.0;
    int image_width = 320;
    int image_height = 240;
    double baseline_m = 0.12;
    double disparity_sigma_px = 0.1;
    int match_window_px = 1;
    // Stereo depth cap: 5.4 m, where the closed-form depth sigma z^2 sigma_d / (f b) reaches a
    // quarter of the paper's 0.4 m voxel, sqrt(0.1 m * f b / sigma_d). Set a priori, not fitted;
    // without it (20 m: the 2 px disparity floor, 14.8 m, limits) XOR flags 13 times the paper's
    // 704 voxels, nearly all far-range noise; with it, 1.5 times (docs/reproduction.md, Road).
    double max_range_m = 5.4;
    int moved_car = 0;  // 1: the far parked car moves 4 m between the epochs (not in the paper)
};

std::vector<SimParam<RoadConfig>> road_table() {
    std::vector<SimParam<RoadConfig>> t{
        {"stations", &RoadConfig::stations, "count: TLS stations for the reference map"},
        {"tls_step_deg", &RoadConfig::tls_step_deg, "deg: TLS angular step"},
        {"drive_m", &RoadConfig::drive_m, "m: distance driven"},
        {"default_frames", &RoadConfig::default_frames, "count: range images over the drive"},
        {"camera_height_m", &RoadConfig::camera_height_m, "m: camera above the road"},
        {"camera_pitch_deg", &RoadConfig::camera_pitch_deg, "deg: camera pitched down"},
        {"image_width", &RoadConfig::image_width, "px: disparity image width"},
        {"image_height", &RoadConfig::image_height, "px: disparity image height"},
        {"baseline_m", &RoadConfig::baseline_m, "m: stereo baseline"},
        {"disparity_sigma_px", &RoadConfig::disparity_sigma_px, "px: disparity noise"},
        {"match_window_px", &RoadConfig::match_window_px,
         "px: stereo matching window the disparity noise is correlated over (1: independent)"},
        {"max_range_m", &RoadConfig::max_range_m,
         "m: stereo depth cap (a pipeline setting; the 2 px disparity floor also limits it)"},
        {"moved_car", &RoadConfig::moved_car,
         "0/1: the far parked car moves 4 m (a removed and an appeared side)"},
    };
    add_common(t);
    return t;
}

constexpr float kLength = 30.0f, kWidth = 10.0f, kRobotY = 4.0f;

TriangleMesh street_scene(Rng& rng) {
    TriangleMesh m = quad_mesh({-5, 2, 0}, {kLength + 10, 0, 0}, {0, 6, 0});
    // Sidewalks with 15 cm kerbs, facades behind them with window sills and door recesses.
    m.append(box_mesh(Eigen::Vector3f(-5, 0, 0), Eigen::Vector3f(kLength + 5, 2, 0.15f)));
    m.append(box_mesh(Eigen::Vector3f(-5, 8, 0), Eigen::Vector3f(kLength + 5, 10, 0.15f)));
    m.append(box_mesh(Eigen::Vector3f(-5, -3, 0), Eigen::Vector3f(kLength + 5, 0, 9)));
    m.append(box_mesh(Eigen::Vector3f(-5, 10, 0), Eigen::Vector3f(kLength + 5, 13, 7)));
    for (float x = -2.0f; x < kLength + 4; x += 3.0f)
        for (float z : {1.1f, 4.0f, 6.5f}) {
            m.append(
                box_mesh(Eigen::Vector3f(x, 0, z), Eigen::Vector3f(x + 1.2f, 0.12f, z + 0.06f)));
            m.append(
                box_mesh(Eigen::Vector3f(x, 9.88f, z), Eigen::Vector3f(x + 1.2f, 10, z + 0.06f)));
        }
    for (float x = 1.0f; x < kLength; x += 8.0f) {
        m.append(cylinder_mesh({x, 1.6f, 0.15f}, {0, 0, 4.5f}, 0.06f, 16, true));  // lamp posts
        m.append(tree_trunk_mesh({x + 4.0f, 8.8f}, 0.15f, 3.2f));
    }
    m.append(car_mesh({-1.0f + static_cast<float>(rng.uniform(0, 2)), 7.0f}, 0.0f));
    return m;
}

}  // namespace

std::vector<std::pair<std::string, std::string>> road_defaults(std::vector<std::string>& help) {
    const auto t = road_table();
    for (const auto& p : t) help.push_back(p.help);
    return describe(t, RoadConfig{});
}

Expected<Built> build_road(const ScenarioSettings& settings, std::uint64_t seed) {
    const auto table = road_table();
    auto cfg = configure(table, settings, "road");
    if (!cfg) return cfg.error();
    const RoadConfig& c = *cfg;
    if (c.stations < 1 || c.tls_step_deg <= 0.01 || c.drive_m <= 0 || c.default_frames < 1 ||
        c.image_width < 8 || c.image_height < 8 || c.baseline_m <= 0 || c.frames < 0 ||
        c.match_window_px < 1 || c.match_window_px % 2 == 0 || c.match_window_px > 63 ||
        !(c.max_range_m > 0))
        return make_error(
            "scenario road: a size, count, step or rate is out of range (match_window_px: odd, "
            "1 to 63)");
    Rng rng(stream_seed(seed, 0x20ad));
    Built b;
    ScenarioPlan& plan = b.plan;
    plan.pose_error = pose_error_of(c);
    Body statics = static_body(street_scene(rng));
    for (float x = 5.0f; x < kLength; x += 8.0f)
        statics.spheres.push_back({{x, 8.8f, 4.0f}, 1.3f});  // tree crowns
    plan.statics.push_back(std::move(statics));
    // The far parked car: static, or an object that moved (both its places are truth).
    const float car_x = 27.0f + static_cast<float>(rng.uniform(0, 2));
    if (c.moved_car) {
        PlannedObject car;
        car.truth.id = 5;
        car.truth.name = "parked car";
        car.truth.shape = "car";
        car.truth.kind = ChangeKind::Moved;
        car.truth.size_m = {4.2f, 1.8f, 1.5f};
        car.before = Body{5, car_mesh({car_x, 7.0f}, 0.0f), {}, false};
        car.after = Body{5, car_mesh({car_x - 4.0f, 7.0f}, 0.0f), {}, false};
        plan.objects.push_back(std::move(car));
    } else {
        plan.statics.push_back(static_body(car_mesh({car_x, 7.0f}, 0.0f)));
    }

    const Eigen::Vector3f sizes[4] = {
        {0.4f, 0.4f, 0.4f}, {0.4f, 0.4f, 0.8f}, {0.8f, 0.15f, 0.6f}, {0.4f, 0.4f, 0.2f}};
    for (int k = 0; k < 4; ++k) {
        PlannedObject o;
        o.truth.id = k + 1;
        o.truth.shape = "box";
        o.truth.kind = ChangeKind::Appeared;
        o.truth.size_m = sizes[k];
        o.truth.name = "box " + std::to_string(k + 1);
        const float x =
            7.0f + 6.0f * static_cast<float>(k) + static_cast<float>(rng.uniform(-0.5, 0.5));
        const float y =
            kRobotY + (k % 2 ? -1.3f : 1.3f) + static_cast<float>(rng.uniform(-0.2, 0.2));
        o.after =
            box_object(k + 1, {x, y, 0.0f}, static_cast<float>(rng.uniform(-0.3, 0.3)), sizes[k]);
        plan.objects.push_back(std::move(o));
    }
    std::sort(
        plan.objects.begin(), plan.objects.end(),
        [](const PlannedObject& a, const PlannedObject& b) { return a.truth.id < b.truth.id; });
    TlsConfig tls;
    tls.horizontal_step_deg = tls.vertical_step_deg = c.tls_step_deg;
    plan.reference_sensor = make_tls(tls);
    for (int k = 0; k < c.stations; ++k)
        plan.stations.push_back(pose_xyz_rpy(kLength * (k + 0.5) / c.stations, k % 2 ? 5.5 : 4.5,
                                             1.5, 0, 0, rng.uniform(0, 360)));
    StereoCameraConfig stereo;
    stereo.width = c.image_width;
    stereo.height = c.image_height;
    stereo.baseline_m = c.baseline_m;
    stereo.disparity_sigma_px = c.disparity_sigma_px;
    stereo.match_window_px = c.match_window_px;
    stereo.max_range_m = c.max_range_m;
    plan.scan_sensor = make_stereo_camera(stereo);
    const int frames = c.frames > 0 ? c.frames : c.default_frames;
    const double speed = 0.5;  // m/s: 30 m in a minute
    for (int i = 0; i < frames; ++i) {
        const double s = frames > 1 ? c.drive_m * i / (frames - 1) : 0.0;
        plan.scan_poses.push_back(
            camera_on_robot(s, kRobotY, 0.0, c.camera_height_m, c.camera_pitch_deg));
        plan.scan_times_s.push_back(s / speed);
    }
    b.parameters = describe(table, c);
    return b;
}

}  // namespace mapdiff::sim::detail
