// The office of Silva Filho, Drews-Jr and Botelho (UFMG and UNEX data): a cluttered office
// scanned by a 2D LiDAR on a pan-tilt unit (a Hokuyo on the UNEX robot) or by a Kinect; about
// 80k points per cloud; three novelties, a person, a box and a cylinder, each in its own scan.

#include <cmath>
#include <numbers>

#include "mapdiff/sim/random.hpp"
#include "mapdiff/sim/scenario_plan.hpp"

namespace mapdiff::sim::detail {

namespace {

struct OfficeConfig : CommonConfig {
    std::string sensor = "tilt";  // tilt (UTM-30LX on a pan-tilt unit), lms200, kinect
    double tilt_min_deg = -35.0;
    double tilt_max_deg = 35.0;
    double sweep_period_s = 2.0;
    double sensor_height_m = 1.0;
};

std::vector<SimParam<OfficeConfig>> office_table() {
    std::vector<SimParam<OfficeConfig>> t{
        {"sensor", &OfficeConfig::sensor, "name: tilt (UTM-30LX), lms200 (tilting) or kinect"},
        {"tilt_min_deg", &OfficeConfig::tilt_min_deg, "deg: lowest tilt of the 2D scanner"},
        {"tilt_max_deg", &OfficeConfig::tilt_max_deg, "deg: highest tilt"},
        {"sweep_period_s", &OfficeConfig::sweep_period_s, "s: one tilt sweep (one 3D scan)"},
        {"sensor_height_m", &OfficeConfig::sensor_height_m, "m: sensor above the floor"},
    };
    add_common(t);
    return t;
}

constexpr float kL = 6.0f, kW = 5.0f, kH = 2.8f;

TriangleMesh office_scene(Rng& rng) {
    auto jitter = [&] { return static_cast<float>(rng.uniform(-0.1, 0.1)); };
    constexpr float half_pi = 0.5f * std::numbers::pi_v<float>;
    TriangleMesh m = room_shell(kL, kW, kH);
    // Desks along the far and side walls, each with a monitor, a chair and a drawer unit.
    const Eigen::Vector2f desks[3] = {{5.6f, 1.2f}, {5.6f, 3.6f}, {2.6f, 4.55f}};
    const float yaws[3] = {half_pi, half_pi, 0.0f};
    for (int k = 0; k < 3; ++k) {
        const Eigen::Vector2f at = desks[k] + Eigen::Vector2f(jitter(), jitter());
        const Eigen::Rotation2Df r(yaws[k]);
        m.append(table_mesh(at, yaws[k], {1.4f, 0.7f, 0.74f}));
        m.append(box_mesh(Eigen::Vector3f(0.5f, 0.04f, 0.32f),
                          Eigen::Isometry3f(Eigen::Translation3f(at.x(), at.y(), 0.97f)) *
                              Eigen::AngleAxisf(yaws[k], Eigen::Vector3f::UnitZ()) *
                              Eigen::Translation3f(0, 0.15f, 0)));
        const Eigen::Vector2f chair = at + r * Eigen::Vector2f(0.0f, -0.65f);
        m.append(chair_mesh(chair, yaws[k] + half_pi + jitter()));
        const Eigen::Vector2f drawers = at + r * Eigen::Vector2f(0.45f, 0.0f);
        m.append(box_mesh(Eigen::Vector3f(drawers.x() - 0.2f, drawers.y() - 0.2f, 0),
                          Eigen::Vector3f(drawers.x() + 0.2f, drawers.y() + 0.2f, 0.6f)));
    }
    m.append(shelf_mesh({0.9f, 0.2f}, half_pi, {0.4f, 1.6f, 2.0f}, 5));
    m.append(shelf_mesh({2.7f, 0.2f}, half_pi, {0.4f, 1.2f, 1.6f}, 4));
    m.append(
        box_mesh(Eigen::Vector3f(4.0f, 0.0f, 0), Eigen::Vector3f(4.9f, 0.5f, 1.3f)));    // cabinet
    m.append(cylinder_mesh({4.0f + jitter(), 4.6f, 0}, {0, 0, 0.4f}, 0.15f, 20, true));  // bin
    m.append(table_mesh({1.5f, 3.2f}, 0.0f, {0.9f, 0.9f, 0.72f}));  // meeting table
    m.append(chair_mesh({1.5f, 3.9f}, -half_pi));
    m.append(
        box_mesh(Eigen::Vector3f(0, 1.6f, 0.9f), Eigen::Vector3f(0.06f, 2.6f, 2.0f)));  // board
    return m;
}

Sensor office_sensor(const OfficeConfig& c) {
    if (c.sensor == "kinect") return make_depth_camera({});
    LineScannerConfig l = c.sensor == "lms200" ? lms200() : utm30lx();
    l.sweep = SweepMode::Tilt;
    l.sweep_min_deg = c.tilt_min_deg;
    l.sweep_max_deg = c.tilt_max_deg;
    l.sweep_period_s = c.sweep_period_s;
    return make_line_scanner(l);
}

Eigen::Isometry3d sensor_pose(const OfficeConfig& c, double x, double y, double yaw_deg) {
    if (c.sensor == "kinect")
        return camera_on_robot(x, y, yaw_deg * std::numbers::pi / 180.0, c.sensor_height_m, 10.0);
    return pose_xyz_rpy(x, y, c.sensor_height_m, 0, 0, yaw_deg);
}

}  // namespace

std::vector<std::pair<std::string, std::string>> office_defaults(std::vector<std::string>& help) {
    const auto t = office_table();
    for (const auto& p : t) help.push_back(p.help);
    return describe(t, OfficeConfig{});
}

Expected<Built> build_office(const ScenarioSettings& settings, std::uint64_t seed) {
    const auto table = office_table();
    auto cfg = configure(table, settings, "office");
    if (!cfg) return cfg.error();
    const OfficeConfig& c = *cfg;
    if (c.sensor != "tilt" && c.sensor != "lms200" && c.sensor != "kinect")
        return make_error("scenario office: sensor must be tilt, lms200 or kinect, not '" +
                          c.sensor + "'");
    if (c.sweep_period_s <= 0 || c.tilt_max_deg <= c.tilt_min_deg || c.frames < 0)
        return make_error("scenario office: the sweep is out of range");
    Rng rng(stream_seed(seed, 0x0ff1ce));
    Built b;
    ScenarioPlan& plan = b.plan;
    plan.pose_error = pose_error_of(c);
    plan.statics.push_back(static_body(office_scene(rng)));

    const float px = 3.5f + static_cast<float>(rng.uniform(-0.3, 0.3));
    const float py = 1.7f + static_cast<float>(rng.uniform(-0.2, 0.2));
    PlannedObject person;
    person.truth = {1, "person", "person", ChangeKind::Appeared, {}, {}, {0.4f, 0.6f, 1.75f}, {}};
    Eigen::Isometry3f pose = Eigen::Isometry3f::Identity();
    pose.translation() = Eigen::Vector3f(px, py, 0);
    pose.linear() =
        Eigen::AngleAxisf(static_cast<float>(rng.uniform(2.5, 3.8)), Eigen::Vector3f::UnitZ())
            .toRotationMatrix();
    person.after = person_body(1, 1.75f, pose);
    PlannedObject box;
    box.truth = {2, "box", "box", ChangeKind::Appeared, {}, {}, {0.5f, 0.4f, 0.45f}, {}};
    box.after = box_object(2, {3.2f + static_cast<float>(rng.uniform(-0.2, 0.2)), 3.3f, 0},
                           static_cast<float>(rng.uniform(0, 1.5)), box.truth.size_m);
    PlannedObject cyl;
    cyl.truth = {3, "cylinder", "cylinder", ChangeKind::Appeared, {}, {}, {0.3f, 0.3f, 0.9f}, {}};
    Body cb;
    cb.object_id = 3;
    cb.mesh = cylinder_mesh({4.3f, 2.6f + static_cast<float>(rng.uniform(-0.2, 0.2)), 0},
                            {0, 0, 0.9f}, 0.15f, 32, true);
    cyl.after = cb;
    plan.objects = {person, box, cyl};

    plan.reference_sensor = office_sensor(c);
    plan.scan_sensor = plan.reference_sensor;
    plan.stations.push_back(sensor_pose(c, 0.8, 2.5, 0.0));
    // Each novelty is scanned `frames` times (default once) from near the reference position,
    // as a robot returning to it would.
    const int per = c.frames > 0 ? c.frames : 1;
    for (int k = 0; k < 3; ++k)
        for (int f = 0; f < per; ++f) {
            plan.scan_poses.push_back(sensor_pose(c, 0.9 + rng.uniform(-0.1, 0.1),
                                                  2.4 + rng.uniform(-0.1, 0.1),
                                                  rng.uniform(-5.0, 5.0)));
            plan.scan_objects.push_back({k + 1});
            plan.scan_times_s.push_back(10.0 * (k * per + f));
        }
    b.parameters = describe(table, c);
    return b;
}

}  // namespace mapdiff::sim::detail
