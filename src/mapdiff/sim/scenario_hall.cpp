// The hall of Katsura et al. 2019 (Sec. VI-A): a 40 x 11 m hall mapped by a FARO Focus3D from
// eight positions; cubes of 10, 20, 30 and 40 cm (two of each) placed in the pathway; a robot
// with a Kinect v2 drives along the hall and takes a frame per second, localised against the
// map with an error of about 10 cm (their Table I).

#include <cmath>
#include <numbers>

#include "mapdiff/sim/random.hpp"
#include "mapdiff/sim/scenario_plan.hpp"

namespace mapdiff::sim::detail {

namespace {

struct HallConfig : CommonConfig {
    double length_m = 40.0;
    double width_m = 11.0;
    double height_m = 6.0;
    int stations = 8;
    double tls_step_deg = 0.3;
    double speed_m_s = 0.5;
    double frame_rate_hz = 1.0;
    double camera_height_m = 0.8;
    double camera_pitch_deg = 25.0;  // down
    double cube_offset_m = 0.9;      // beside the path
};

std::vector<SimParam<HallConfig>> hall_table() {
    std::vector<SimParam<HallConfig>> t{
        {"length_m", &HallConfig::length_m, "m: hall length"},
        {"width_m", &HallConfig::width_m, "m: hall width"},
        {"height_m", &HallConfig::height_m, "m: ceiling height"},
        {"stations", &HallConfig::stations, "count: TLS stations for the reference map"},
        {"tls_step_deg", &HallConfig::tls_step_deg, "deg: TLS angular step"},
        {"speed_m_s", &HallConfig::speed_m_s, "m/s: robot speed"},
        {"frame_rate_hz", &HallConfig::frame_rate_hz, "Hz: RGB-D frames per second"},
        {"camera_height_m", &HallConfig::camera_height_m, "m: camera above the floor"},
        {"camera_pitch_deg", &HallConfig::camera_pitch_deg, "deg: camera pitched down"},
        {"cube_offset_m", &HallConfig::cube_offset_m, "m: cubes' distance beside the path"},
    };
    add_common(t);
    return t;
}

// The robot's path: a gentle S through the hall, as a planner would route it.
std::vector<Eigen::Vector2d> path_of(const HallConfig& c) {
    return {{1.5, 0.5 * c.width_m},
            {0.5 * c.length_m, 0.5 * c.width_m - 1.0},
            {c.length_m - 1.5, 0.5 * c.width_m}};
}

// Position and heading after `s` metres along the polyline (clamped at its end).
std::pair<Eigen::Vector2d, double> along(const std::vector<Eigen::Vector2d>& path, double s) {
    for (std::size_t i = 0; i + 1 < path.size(); ++i) {
        const Eigen::Vector2d d = path[i + 1] - path[i];
        const double len = d.norm();
        if (s <= len || i + 2 == path.size()) {
            const double t = std::min(s, len) / len;
            return {path[i] + t * d, std::atan2(d.y(), d.x())};
        }
        s -= len;
    }
    return {path.back(), 0.0};
}

double path_length(const std::vector<Eigen::Vector2d>& path) {
    double l = 0;
    for (std::size_t i = 0; i + 1 < path.size(); ++i) l += (path[i + 1] - path[i]).norm();
    return l;
}

void add_structure(ScenarioPlan& plan, const HallConfig& c, Rng& rng) {
    const float l = static_cast<float>(c.length_m), w = static_cast<float>(c.width_m);
    TriangleMesh m = room_shell(l, w, static_cast<float>(c.height_m));
    for (float x = 2.5f; x < l - 1.0f; x += 5.0f) {
        m.append(pillar_mesh({x, 0.3f}, 0.6f, static_cast<float>(c.height_m)));
        m.append(pillar_mesh({x, w - 0.3f}, 0.6f, static_cast<float>(c.height_m)));
    }
    // Seating groups and shelving along the walls, placed a little differently per seed.
    for (float x : {5.0f, 15.0f, 25.0f, 35.0f}) {
        const float side = rng.bernoulli(0.5) ? 1.6f : w - 1.6f;
        const Eigen::Vector2f at(x + static_cast<float>(rng.uniform(-1.0, 1.0)), side);
        m.append(table_mesh(at, 0.0f, {1.6f, 0.8f, 0.74f}));
        m.append(chair_mesh(at + Eigen::Vector2f(0.0f, 0.7f), -0.5f * std::numbers::pi_v<float>));
        m.append(chair_mesh(at + Eigen::Vector2f(0.0f, -0.7f), 0.5f * std::numbers::pi_v<float>));
    }
    m.append(shelf_mesh({0.35f, 2.5f}, 0.0f, {0.5f, 1.8f, 2.0f}, 5));
    m.append(shelf_mesh({l - 0.35f, w - 2.5f}, std::numbers::pi_v<float>, {0.5f, 1.8f, 2.0f}, 5));
    plan.statics.push_back(static_body(std::move(m)));
}

void add_cubes(ScenarioPlan& plan,
               const HallConfig& c,
               const std::vector<Eigen::Vector2d>& path,
               Rng& rng) {
    const float sizes[4] = {0.1f, 0.2f, 0.3f, 0.4f};
    const double total = path_length(path);
    for (int k = 0; k < 8; ++k) {
        const double s = total * (0.1 + 0.8 * k / 7.0) + rng.uniform(-0.5, 0.5);
        auto [p, heading] = along(path, s);
        const double side = (k % 2 ? 1.0 : -1.0) * (c.cube_offset_m + rng.uniform(-0.2, 0.2));
        const Eigen::Vector2d at =
            p + side * Eigen::Vector2d(-std::sin(heading), std::cos(heading));
        const float edge = sizes[k % 4];
        PlannedObject o;
        o.truth.id = k + 1;
        o.truth.name = "cube " + std::to_string(static_cast<int>(std::lround(edge * 100))) + " cm";
        o.truth.shape = "cube";
        o.truth.kind = ChangeKind::Appeared;
        o.truth.size_m = Eigen::Vector3f::Constant(edge);
        o.after = box_object(k + 1, {static_cast<float>(at.x()), static_cast<float>(at.y()), 0.0f},
                             static_cast<float>(rng.uniform(0.0, 0.5 * std::numbers::pi)),
                             o.truth.size_m);
        plan.objects.push_back(std::move(o));
    }
}

}  // namespace

std::vector<std::pair<std::string, std::string>> hall_defaults(std::vector<std::string>& help) {
    const auto t = hall_table();
    for (const auto& p : t) help.push_back(p.help);
    return describe(t, HallConfig{});
}

Expected<Built> build_hall(const ScenarioSettings& settings, std::uint64_t seed) {
    const auto table = hall_table();
    auto cfg = configure(table, settings, "hall");
    if (!cfg) return cfg.error();
    const HallConfig& c = *cfg;
    if (c.length_m < 10 || c.width_m < 4 || c.height_m < 2.5 || c.stations < 1 ||
        c.tls_step_deg <= 0.01 || c.speed_m_s <= 0 || c.frame_rate_hz <= 0 || c.frames < 0)
        return make_error("scenario hall: a size, count, step or rate is out of range");
    Rng rng(stream_seed(seed, 0x4a11));
    Built b;
    ScenarioPlan& plan = b.plan;
    plan.pose_error = pose_error_of(c);
    const auto path = path_of(c);
    add_structure(plan, c, rng);
    add_cubes(plan, c, path, rng);

    TlsConfig tls;
    tls.horizontal_step_deg = tls.vertical_step_deg = c.tls_step_deg;
    plan.reference_sensor = make_tls(tls);
    for (int k = 0; k < c.stations; ++k) {
        const double x = c.length_m * (k + 0.5) / c.stations;
        const double y = c.width_m * (k % 2 ? 0.7 : 0.3);
        plan.stations.push_back(pose_xyz_rpy(x, y, 1.5, 0, 0, rng.uniform(0.0, 360.0)));
    }
    plan.scan_sensor = make_depth_camera({});
    const double length = path_length(path);
    const int frames =
        c.frames > 0 ? c.frames : static_cast<int>(length / c.speed_m_s * c.frame_rate_hz) + 1;
    for (int i = 0; i < frames; ++i) {
        const double t = i / c.frame_rate_hz;
        auto [p, heading] = along(path, std::min(length, c.speed_m_s * t));
        plan.scan_poses.push_back(
            camera_on_robot(p.x(), p.y(), heading, c.camera_height_m, c.camera_pitch_deg));
        plan.scan_times_s.push_back(t);
    }
    b.parameters = describe(table, c);
    return b;
}

}  // namespace mapdiff::sim::detail
