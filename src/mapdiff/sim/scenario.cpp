#include "mapdiff/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <set>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/sim/random.hpp"
#include "mapdiff/sim/raycast.hpp"
#include "mapdiff/sim/scenario_plan.hpp"

namespace mapdiff::sim {

namespace detail {

std::string format_value(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", v);
    return buf;
}

Body static_body(TriangleMesh mesh) {
    Body b;
    b.object_id = kStaticObject;
    b.mesh = std::move(mesh);
    return b;
}

Eigen::Isometry3d pose_xyz_rpy(
    double x, double y, double z, double roll_deg, double pitch_deg, double yaw_deg) {
    constexpr double k = std::numbers::pi / 180.0;
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.translation() = Eigen::Vector3d(x, y, z);
    p.linear() = (Eigen::AngleAxisd(yaw_deg * k, Eigen::Vector3d::UnitZ()) *
                  Eigen::AngleAxisd(pitch_deg * k, Eigen::Vector3d::UnitY()) *
                  Eigen::AngleAxisd(roll_deg * k, Eigen::Vector3d::UnitX()))
                     .toRotationMatrix();
    return p;
}

Eigen::Isometry3d camera_on_robot(
    double x, double y, double yaw_rad, double height_m, double pitch_down_deg) {
    // Optical frame (x right, y down, z forward) in a body frame (x forward, y left, z up).
    Eigen::Matrix3d optical_in_body;
    optical_in_body << 0, 0, 1, -1, 0, 0, 0, -1, 0;
    Eigen::Isometry3d p = Eigen::Isometry3d::Identity();
    p.translation() = Eigen::Vector3d(x, y, height_m);
    p.linear() =
        (Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()) *
         Eigen::AngleAxisd(pitch_down_deg * std::numbers::pi / 180.0, Eigen::Vector3d::UnitY()))
            .toRotationMatrix() *
        optical_in_body;
    return p;
}

}  // namespace detail

namespace {

using detail::PlannedObject;
using detail::ScenarioPlan;

constexpr std::uint64_t kReferenceStream = 1, kScanStream = 2, kPoseStream = 3;

void set_change(PointCloud& cloud, const std::set<std::int32_t>& changed_ids) {
    const auto ids = cloud.field("object_id")->as<std::int32_t>();
    auto change = cloud.add_field("change", ScalarType::UInt8).as<std::uint8_t>();
    for (std::size_t i = 0; i < ids.size(); ++i) change[i] = changed_ids.count(ids[i]) ? 1 : 0;
}

Scene epoch_scene(const ScenarioPlan& plan, bool before, const std::vector<std::int32_t>* only) {
    Scene scene;
    for (const Body& b : plan.statics) scene.add(b);
    for (const PlannedObject& o : plan.objects) {
        const auto& body = before ? o.before : o.after;
        if (!body) continue;
        if (only && !only->empty() &&
            std::find(only->begin(), only->end(), o.truth.id) == only->end())
            continue;
        scene.add(*body);
    }
    return scene;
}

struct ReferenceMap {
    std::vector<PointCloud> scans;  // sensor frame
    PointCloud merged;              // world frame
};

Expected<ReferenceMap> map_reference(const ScenarioPlan& plan,
                                     std::uint64_t seed,
                                     const RunContext& ctx) {
    auto caster = RayCaster::create(epoch_scene(plan, true, nullptr), ctx.threads);
    if (!caster) return caster.error();
    std::set<std::int32_t> gone;
    for (const PlannedObject& o : plan.objects)
        if (o.truth.kind != ChangeKind::Appeared) gone.insert(o.truth.id);
    ReferenceMap map;
    std::vector<PointCloud> world;
    for (std::size_t s = 0; s < plan.stations.size(); ++s) {
        ctx.report("reference", static_cast<double>(s) / plan.stations.size());
        PointCloud local = simulate_scan(*caster, plan.reference_sensor, plan.stations[s],
                                         stream_seed(seed, kReferenceStream, s), ctx.threads);
        set_change(local, gone);
        world.push_back(transformed(local, plan.stations[s]));
        map.scans.push_back(std::move(local));
    }
    map.merged = concatenate(world, nullptr);
    map.merged.sensor_pose.reset();
    return map;
}

// Estimated poses: the true pose, then drift (accumulated per metre travelled) and an
// independent localisation error, both planar, applied in the world frame.
std::vector<Eigen::Isometry3d> estimate_poses(const ScenarioPlan& plan, std::uint64_t seed) {
    const detail::PoseErrorConfig& e = plan.pose_error;
    constexpr double k = std::numbers::pi / 180.0;
    std::vector<Eigen::Isometry3d> out;
    Eigen::Vector2d drift = Eigen::Vector2d::Zero();
    double drift_yaw = 0.0;
    for (std::size_t i = 0; i < plan.scan_poses.size(); ++i) {
        Rng rng(stream_seed(seed, kPoseStream, i));
        const Eigen::Isometry3d& truth = plan.scan_poses[i];
        if (i > 0) {
            const double step =
                (truth.translation() - plan.scan_poses[i - 1].translation()).head<2>().norm();
            const double s = std::sqrt(step);
            drift += s * e.drift_sigma_m_per_sqrt_m * Eigen::Vector2d(rng.normal(), rng.normal());
            drift_yaw += s * e.drift_yaw_sigma_deg_per_sqrt_m * k * rng.normal();
        }
        const Eigen::Vector2d local =
            e.localisation_sigma_m * Eigen::Vector2d(rng.normal(), rng.normal());
        const double yaw = drift_yaw + e.localisation_yaw_sigma_deg * k * rng.normal();
        // The heading error turns the sensor about its own vertical axis.
        Eigen::Isometry3d est = truth;
        est.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * truth.linear();
        est.translation().head<2>() += drift + local;
        out.push_back(est);
    }
    return out;
}

Expected<std::vector<SimulatedScan>> take_scans(const ScenarioPlan& plan,
                                                std::uint64_t seed,
                                                const RunContext& ctx) {
    std::set<std::int32_t> arrived;
    for (const PlannedObject& o : plan.objects)
        if (o.truth.kind != ChangeKind::Removed) arrived.insert(o.truth.id);
    const std::vector<Eigen::Isometry3d> estimated = estimate_poses(plan, seed);
    std::vector<SimulatedScan> scans(plan.scan_poses.size());
    // One caster per distinct set of objects present (most scenarios have one).
    std::map<std::vector<std::int32_t>, std::vector<std::size_t>> groups;
    for (std::size_t i = 0; i < scans.size(); ++i)
        groups[i < plan.scan_objects.size() ? plan.scan_objects[i] : std::vector<std::int32_t>{}]
            .push_back(i);
    std::size_t done = 0;
    for (const auto& [objects, indices] : groups) {
        auto caster = RayCaster::create(epoch_scene(plan, false, &objects), ctx.threads);
        if (!caster) return caster.error();
        for (std::size_t i : indices) {
            ctx.report("scans", static_cast<double>(done++) / scans.size());
            SimulatedScan& s = scans[i];
            const std::uint64_t stream = stream_seed(seed, kScanStream, i);
            s.cloud = i < plan.scan_end_poses.size()
                          ? simulate_moving_scan(*caster, plan.scan_sensor, plan.scan_poses[i],
                                                 plan.scan_end_poses[i], stream, ctx.threads)
                          : simulate_scan(*caster, plan.scan_sensor, plan.scan_poses[i], stream,
                                          ctx.threads);
            set_change(s.cloud, arrived);
            s.true_pose = plan.scan_poses[i];
            s.estimated_pose = estimated[i];
            s.time_s = i < plan.scan_times_s.size() ? plan.scan_times_s[i] : static_cast<double>(i);
        }
    }
    return scans;
}

std::vector<ObjectTruth> object_truth(const ScenarioPlan& plan) {
    std::vector<ObjectTruth> out;
    for (const PlannedObject& o : plan.objects) {
        ObjectTruth t = o.truth;
        if (o.before) t.reference_box = bounds(*o.before);
        if (o.after) t.current_box = bounds(*o.after);
        t.scans.clear();
        if (o.after)
            for (std::size_t i = 0; i < plan.scan_poses.size(); ++i) {
                const bool all = i >= plan.scan_objects.size() || plan.scan_objects[i].empty();
                if (all ||
                    std::count(plan.scan_objects[i].begin(), plan.scan_objects[i].end(), t.id))
                    t.scans.push_back(static_cast<int>(i));
            }
        out.push_back(std::move(t));
    }
    return out;
}

struct Entry {
    const char* name;
    const char* summary;
    Expected<detail::Built> (*build)(const ScenarioSettings&, std::uint64_t);
    std::vector<std::pair<std::string, std::string>> (*defaults)(std::vector<std::string>&);
};

const std::vector<Entry>& entries() {
    static const std::vector<Entry> e{
        {"hall",
         "40 x 11 m hall mapped from 8 TLS stations; cubes of 10-40 cm appear at 8 places; a "
         "Kinect v2 on a robot, a frame per second (Katsura et al. 2019)",
         detail::build_hall, detail::hall_defaults},
        {"road",
         "30 x 10 m road mapped from 3 TLS stations; four boxes appear; a stereo camera on a "
         "robot driving 30 m straight (Katsura et al. 2019)",
         detail::build_road, detail::road_defaults},
        {"office",
         "cluttered office scanned by a tilting 2D LiDAR (or a Kinect); a person, a box and a "
         "cylinder appear, one per scan (Silva Filho et al.)",
         detail::build_office, detail::office_defaults},
        {"plant",
         "two-level industrial hall (tanks, machinery, pipes, a grating mezzanine on posts, "
         "stairs); 16 objects appear, disappear or move between sorties; a spinning 2D LiDAR "
         "makes a 3D scan every 3 s along a patrol, the reference from an earlier sortie "
         "(TRADR power plant)",
         detail::build_plant, detail::plant_defaults},
        {"street",
         "100 m street with facades, sidewalks, poles and trees; parked cars and pedestrians "
         "leave, arrive and move between drives; a spinning LiDAR (HDL-64E) on a car, the "
         "reference from an earlier drive (TRADR Clausiusstrasse)",
         detail::build_street, detail::street_defaults},
    };
    return e;
}

}  // namespace

std::string_view change_kind_name(ChangeKind kind) {
    switch (kind) {
        case ChangeKind::Appeared:
            return "appeared";
        case ChangeKind::Removed:
            return "removed";
        case ChangeKind::Moved:
            return "moved";
    }
    return "";
}

const std::vector<ScenarioInfo>& scenarios() {
    static const std::vector<ScenarioInfo> list = [] {
        std::vector<ScenarioInfo> out;
        for (const Entry& e : entries()) {
            ScenarioInfo info{e.name, e.summary, {}, {}};
            info.defaults = e.defaults(info.help);
            out.push_back(std::move(info));
        }
        return out;
    }();
    return list;
}

Expected<Simulation> simulate_scenario(std::string_view name,
                                       std::uint64_t seed,
                                       const ScenarioSettings& settings,
                                       const RunContext& ctx) {
    const Entry* entry = nullptr;
    for (const Entry& e : entries())
        if (name == e.name) entry = &e;
    if (!entry) {
        std::string message = "unknown scenario '";
        message.append(name).append("' (known: hall, road, office, plant, street)");
        return make_error(std::move(message));
    }
    auto built = entry->build(settings, seed);
    if (!built) return built.error();
    const ScenarioPlan& plan = built->plan;
    Simulation sim;
    sim.scenario = std::string(name);
    sim.seed = seed;
    sim.parameters = built->parameters;
    sim.reference_sensor = plan.reference_sensor.name;
    sim.scan_sensor = plan.scan_sensor.name;
    sim.stations = plan.stations;
    sim.station_times_s = plan.station_times_s;
    sim.station_times_s.resize(plan.stations.size(), 0.0);
    auto reference = map_reference(plan, seed, ctx);
    if (!reference) return reference.error();
    sim.reference_scans = std::move(reference->scans);
    sim.reference = std::move(reference->merged);
    auto scans = take_scans(plan, seed, ctx);
    if (!scans) return scans.error();
    sim.scans = std::move(scans).value();
    sim.objects = object_truth(plan);
    return sim;
}

VoxelMap<VoxelTruth> truth_voxels(const PointCloud& cloud,
                                  std::span<const std::uint8_t> change,
                                  double voxel_size_m) {
    VoxelMap<VoxelTruth> map(voxel_size_m);
    const double inv = 1.0 / voxel_size_m;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        if (!is_finite(cloud.points[i])) continue;
        const Eigen::Vector3d w = cloud.world(i) * inv;
        const VoxelKey key{static_cast<std::int32_t>(std::floor(w.x())),
                           static_cast<std::int32_t>(std::floor(w.y())),
                           static_cast<std::int32_t>(std::floor(w.z()))};
        VoxelTruth& cell = map[key];
        ++cell.points;
        if (i < change.size() && change[i]) ++cell.changed_points;
    }
    return map;
}

std::vector<PointCloud> station_scans(const Simulation& s) {
    std::vector<PointCloud> scans;
    for (std::size_t k = 0; k < s.reference_scans.size() && k < s.stations.size(); ++k) {
        PointCloud c = transform_to_origin(s.reference_scans[k], s.stations[k], s.reference.origin);
        c.sensor_pose = s.stations[k];
        scans.push_back(std::move(c));
    }
    return scans;
}

std::vector<std::uint8_t> change_labels(const PointCloud& cloud) {
    const Field* f = cloud.field("change");
    if (!f) return {};
    std::vector<std::uint8_t> out(f->size());
    for (std::size_t i = 0; i < out.size(); ++i) out[i] = f->get(i) != 0 ? 1 : 0;
    return out;
}

}  // namespace mapdiff::sim
