// occupancy: ray casting against OctoMap's insertPointCloud on the same scan, in the same run, and
// the detect step's stages on the goal case.
//
// Hall cases: a 40 x 20 x 6 m hall with a few pillars, scanned from its middle by a
// spinning-LiDAR pattern (32 beams over +-15 deg elevation, 3,200 azimuth steps = 102,400
// points, ranges up to about 22 m) at 7.5 cm, the paper's resolution.
//   BM_OctomapInsert   octomap::OcTree::insertPointCloud into an empty tree (its ray casting and
//                      log-odds update; lazy_eval off, discretize off).
//   BM_OursInsert      OccupancyMap::insert_scan, the same semantics, into an empty map.
//   BM_OursVisibility  the detect-time pass (occupancy_visibility): every beam walked through a
//                      map built from that scan, marking crossed occupied voxels.
//   BM_OccupancyDetect the whole detect step of the method (ground, raycast, both distances).
//
// Goal cases (issue: "under 60 ms per 100k-point scan against a 600k-voxel map on one core"):
// a 50 x 25 x 6 m hall with eight pillars and crates, mapped as an ideal occupancy grid at
// 7.5 cm (every surface voxel occupied, 639,568 of them, the air free), three
// crates of the map gone and three new ones in the scan; the scan is the simulator's HDL-64E
// (64 beams, -24.8 to +2 deg, its noise and dropouts) at 800 rpm from 1.8 m up: about 99k points.
//   BM_GoalOctomapInsert  insertPointCloud of that scan into an empty OcTree.
//   BM_GoalOursInsert     insert_scan of that scan into an empty map.
//   BM_GoalRaycast        the detect-time ray casting (cast_visibility) against the goal map.
//   BM_GoalDetect         occupancy::detect with the defaults; counters give each stage's mean
//                         milliseconds (ground, raycast, appearing, disappearing).
// Each takes the thread count as its argument (1 = one core); OctoMap is single-threaded.

#include <benchmark/benchmark.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>

#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_cull.hpp"
#include "mapdiff/methods/occupancy_forest.hpp"
#include "mapdiff/methods/occupancy_map.hpp"
#include "mapdiff/methods/occupancy_visibility.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/sim/raycast.hpp"
#include "mapdiff/sim/sensors.hpp"

namespace {

using namespace mapdiff;
using namespace mapdiff::occupancy;

const Eigen::Vector3f kSensor(0.3f, 0.2f, 1.2f);

// First hit of a ray from kSensor in the hall: walls, floor, ceiling and four pillars.
float hit_range(const Eigen::Vector3f& d) {
    const Eigen::Vector3f lo(-20, -10, 0), hi(20, 10, 6);
    float t = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
        if (d[a] > 0) t = std::min(t, (hi[a] - kSensor[a]) / d[a]);
        if (d[a] < 0) t = std::min(t, (lo[a] - kSensor[a]) / d[a]);
    }
    for (float px : {-8.0f, 8.0f})
        for (float py : {-4.0f, 4.0f}) {
            // Pillar 0.6 x 0.6 m, full height.
            float t0 = 0, t1 = t;
            bool in = true;
            const float blo[2] = {px - 0.3f, py - 0.3f}, bhi[2] = {px + 0.3f, py + 0.3f};
            for (int a = 0; a < 2 && in; ++a) {
                if (std::abs(d[a]) < 1e-9f) {
                    in = kSensor[a] >= blo[a] && kSensor[a] <= bhi[a];
                    continue;
                }
                float ta = (blo[a] - kSensor[a]) / d[a], tb = (bhi[a] - kSensor[a]) / d[a];
                if (ta > tb) std::swap(ta, tb);
                t0 = std::max(t0, ta);
                t1 = std::min(t1, tb);
                in = t0 <= t1;
            }
            if (in && t0 > 0) t = std::min(t, t0);
        }
    return t;
}

const std::vector<Eigen::Vector3f>& scan() {
    static const std::vector<Eigen::Vector3f> pts = [] {
        std::vector<Eigen::Vector3f> out;
        const int beams = 32, steps = 3200;
        for (int b = 0; b < beams; ++b) {
            const double el = (-15.0 + 30.0 * b / (beams - 1)) * std::numbers::pi / 180;
            for (int s = 0; s < steps; ++s) {
                const double az = 2 * std::numbers::pi * s / steps;
                const Eigen::Vector3f d(static_cast<float>(std::cos(el) * std::cos(az)),
                                        static_cast<float>(std::cos(el) * std::sin(az)),
                                        static_cast<float>(std::sin(el)));
                out.push_back(kSensor + d * hit_range(d));
            }
        }
        return out;
    }();
    return pts;
}

void BM_OctomapInsert(benchmark::State& state) {
    octomap::Pointcloud pc;
    for (const auto& p : scan()) pc.push_back(p.x(), p.y(), p.z());
    const octomap::point3d origin(kSensor.x(), kSensor.y(), kSensor.z());
    std::size_t leaves = 0;
    for (auto _ : state) {
        octomap::OcTree tree(0.075);
        tree.insertPointCloud(pc, origin, -1, false, false);
        leaves = tree.getNumLeafNodes();
        benchmark::DoNotOptimize(leaves);
    }
    state.counters["leaves"] = static_cast<double>(leaves);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scan().size()));
}

void BM_OursInsert(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    std::size_t blocks = 0;
    for (auto _ : state) {
        OccupancyMap map(0.075);
        map.insert_scan(scan(), kSensor, 0.0, threads);
        blocks = map.block_count();
        benchmark::DoNotOptimize(blocks);
    }
    state.counters["blocks"] = static_cast<double>(blocks);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scan().size()));
}

void BM_OursVisibility(benchmark::State& state) {
    const int threads = static_cast<int>(state.range(0));
    OccupancyMap map(0.075);
    map.insert_scan(scan(), kSensor, 0.0, 0);
    VoxelMap<std::uint8_t> occupied(0.075);
    for (const VoxelKey& k : map.occupied_keys()) occupied.insert(k);
    std::uint64_t walked = 0;
    for (auto _ : state) {
        const Visibility v = cast_visibility(map, occupied, scan(), {}, kSensor, 0.0, threads);
        walked = v.voxels_walked;
        benchmark::DoNotOptimize(walked);
    }
    state.counters["voxels_walked"] = static_cast<double>(walked);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scan().size()));
}

void BM_OccupancyDetect(benchmark::State& state) {
    RunContext ctx;
    ctx.threads = static_cast<int>(state.range(0));
    PointCloud cloud;
    cloud.points = scan();
    cloud.width = static_cast<std::uint32_t>(cloud.size());
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = kSensor.cast<double>();
    cloud.sensor_pose = pose;
    auto detector = make_detector("occupancy", {});
    auto model = (*detector)->build(cloud, ctx);
    if (!model) {
        state.SkipWithError(model.error().message.c_str());
        return;
    }
    std::vector<StageTime> timings;
    for (auto _ : state) {
        auto result = (*detector)->detect(**model, cloud, ctx);
        timings = result->timings;
        benchmark::DoNotOptimize(result);
    }
    for (const StageTime& t : timings) state.counters[t.stage + "_ms"] = t.ms;  // last run

    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scan().size()));
}

// ---- goal case ---------------------------------------------------------------------------------

struct Solid {
    Eigen::Vector3f lo, hi;
};

struct GoalScene {
    occupancy::Model model;
    PointCloud scan;  // world frame, with its sensor pose
};

const Eigen::Vector3f kGoalSensor(0.3f, 0.2f, 1.8f);
const Solid kGoalHall{{-25, -12.5f, -0.03f}, {25, 12.5f, 5.97f}};

std::vector<Solid> goal_solids(bool map) {
    std::vector<Solid> s;
    for (float x : {-18.0f, -6.0f, 6.0f, 18.0f})  // pillars
        for (float y : {-6.0f, 6.0f})
            s.push_back({{x - 0.3f, y - 0.3f, 0}, {x + 0.3f, y + 0.3f, 6}});
    for (int i = 0; i < 6; ++i) {  // crates in both
        const float x = -20.0f + 8.0f * static_cast<float>(i), y = i % 2 ? 9.0f : -9.0f;
        s.push_back({{x, y, 0}, {x + 1.2f, y + 0.8f, 1.0f}});
    }
    const float gone[3][2] = {{-12, 3}, {2, -4}, {14, 2}},
                added[3][2] = {{-3, 3}, {10, -3}, {20, 7}};
    for (const auto& c : map ? gone : added)
        s.push_back({{c[0], c[1], 0}, {c[0] + 1, c[1] + 1, 1}});
    return s;
}

// An ideal map of the hall and the map's solids: voxels cut by a surface occupied (log-odds at
// the upper clamp), the air free (lower clamp), inside the solids unobserved.
OccupancyMap goal_map(float res) {
    OccupancyMap map(res);
    const float occupied = logit(0.971), free = logit(0.1192);
    auto range = [&](const Solid& b, VoxelKey& k0, VoxelKey& k1) {
        k0 = voxel_key(b.lo, 1.0f / res);
        k1 = voxel_key(b.hi, 1.0f / res);
    };
    // Closed-box overlap and containment in the open box, of voxel k.
    auto cuts = [&](const Solid& b, const VoxelKey& k, bool& touches, bool& inside) {
        const Eigen::Vector3f a(static_cast<float>(k.x) * res, static_cast<float>(k.y) * res,
                                static_cast<float>(k.z) * res);
        const Eigen::Vector3f e = a + Eigen::Vector3f::Constant(res);
        touches = (a.array() <= b.hi.array()).all() && (e.array() >= b.lo.array()).all();
        inside = (a.array() > b.lo.array()).all() && (e.array() < b.hi.array()).all();
    };
    VoxelKey k0, k1;
    range(kGoalHall, k0, k1);
    for (std::int32_t z = k0.z; z <= k1.z; ++z)
        for (std::int32_t y = k0.y; y <= k1.y; ++y)
            for (std::int32_t x = k0.x; x <= k1.x; ++x) {
                bool touches = false, inside = false;
                cuts(kGoalHall, {x, y, z}, touches, inside);
                if (touches) map.set({x, y, z}, inside ? free : occupied);
            }
    for (const Solid& b : goal_solids(true)) {
        range(b, k0, k1);
        for (std::int32_t z = k0.z; z <= k1.z; ++z)
            for (std::int32_t y = k0.y; y <= k1.y; ++y)
                for (std::int32_t x = k0.x; x <= k1.x; ++x) {
                    bool touches = false, inside = false;
                    cuts(b, {x, y, z}, touches, inside);
                    if (touches && map.observed({x, y, z}))
                        map.set({x, y, z},
                                inside ? std::numeric_limits<float>::quiet_NaN() : occupied);
                }
    }
    return map;
}

PointCloud goal_scan() {
    sim::Scene scene;
    sim::Body hall;
    hall.mesh = sim::box_mesh(kGoalHall.lo, kGoalHall.hi);
    scene.add(hall);
    std::int32_t id = 1;
    for (const Solid& b : goal_solids(false)) {
        sim::Body body;
        body.object_id = id++;
        body.mesh = sim::box_mesh(b.lo, b.hi);
        scene.add(std::move(body));
    }
    auto caster = sim::RayCaster::create(scene, 0);
    if (!caster) return {};
    sim::SpinningLidarConfig lidar = sim::spinning_lidar(sim::LidarModel::Hdl64e);
    lidar.rpm = 800;
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translation() = kGoalSensor.cast<double>();
    PointCloud cloud = sim::simulate_scan(*caster, sim::make_spinning_lidar(lidar), pose, 1, 0);
    for (auto& p : cloud.points) p += kGoalSensor;
    cloud.sensor_pose = pose;
    return cloud;
}

const GoalScene& goal_scene() {
    static const GoalScene scene = [] {
        GoalScene g;
        g.model.map = goal_map(0.075f);
        g.model.occupied = VoxelMap<std::uint8_t>(0.075);
        std::vector<Eigen::Vector3f> centres;
        for (const VoxelKey& k : g.model.map.occupied_keys()) {
            g.model.occupied.insert(k);
            centres.push_back(g.model.map.centre(k));
        }
        g.model.centre_groups = runs_by_block(g.model.map.occupied_keys(), centres);
        g.model.centres = std::make_shared<const std::vector<Eigen::Vector3f>>(std::move(centres));
        g.model.beams = std::make_shared<const BeamIndex>(g.model.map);
        g.scan = goal_scan();
        return g;
    }();
    return scene;
}

void goal_counters(benchmark::State& state) {
    const GoalScene& g = goal_scene();
    state.counters["points"] = static_cast<double>(g.scan.size());
    state.counters["map_occupied"] = static_cast<double>(g.model.centres->size());
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(g.scan.size()));
}

void BM_GoalOctomapInsert(benchmark::State& state) {
    const GoalScene& g = goal_scene();
    octomap::Pointcloud pc;
    for (const auto& p : g.scan.points) pc.push_back(p.x(), p.y(), p.z());
    const octomap::point3d origin(kGoalSensor.x(), kGoalSensor.y(), kGoalSensor.z());
    for (auto _ : state) {
        octomap::OcTree tree(0.075);
        tree.insertPointCloud(pc, origin, -1, false, false);
        benchmark::DoNotOptimize(tree.getNumLeafNodes());
    }
    goal_counters(state);
}

void BM_GoalOursInsert(benchmark::State& state) {
    const GoalScene& g = goal_scene();
    for (auto _ : state) {
        OccupancyMap map(0.075);
        map.insert_scan(g.scan.points, kGoalSensor, 0.0, static_cast<int>(state.range(0)));
        benchmark::DoNotOptimize(map.block_count());
    }
    goal_counters(state);
}

// The ray casting's per-map part (free boxes, packed masks): built once with the model.
void BM_GoalBeamIndex(benchmark::State& state) {
    const GoalScene& g = goal_scene();
    for (auto _ : state) {
        const BeamIndex index(g.model.map);
        benchmark::DoNotOptimize(&index);
    }
    goal_counters(state);
}

void BM_GoalRaycast(benchmark::State& state) {
    const GoalScene& g = goal_scene();
    std::uint64_t walked = 0;
    for (auto _ : state) {
        const Visibility v =
            cast_visibility(g.model.map, g.model.occupied, g.scan.points, {}, kGoalSensor, 0.0,
                            static_cast<int>(state.range(0)), g.model.beams.get());
        walked = v.voxels_walked;
        benchmark::DoNotOptimize(walked);
    }
    state.counters["voxels_walked"] = static_cast<double>(walked);
    goal_counters(state);
}

// One detect per iteration of `model` against the goal scan, with the stage times averaged.
void goal_detect(benchmark::State& state,
                 const occupancy::Model& model,
                 const occupancy::Config& config) {
    const GoalScene& g = goal_scene();
    RunContext ctx;
    ctx.threads = static_cast<int>(state.range(0));
    std::map<std::string, double> stage_ms;
    std::size_t changed = 0, gone = 0;
    for (auto _ : state) {
        auto result = occupancy::detect(model, g.scan, config, ctx);
        if (!result) {
            state.SkipWithError(result.error().message.c_str());
            return;
        }
        for (const StageTime& t : result->timings) stage_ms[t.stage] += t.ms;
        changed = std::count(result->scan_change.begin(), result->scan_change.end(), 1);
        gone = std::count(result->reference_change.begin(), result->reference_change.end(), 1);
    }
    for (const auto& [stage, ms] : stage_ms)
        state.counters[stage + "_ms"] = benchmark::Counter(ms, benchmark::Counter::kAvgIterations);
    state.counters["new_points"] = static_cast<double>(changed);
    state.counters["gone_voxels"] = static_cast<double>(gone);
    goal_counters(state);
}

void BM_GoalDetect(benchmark::State& state) {
    goal_detect(state, goal_scene().model, occupancy::Config{});
}

// The same with the shipped forest and the angular noise it was trained with (0.25 deg): what a
// user of `classifier=forest` pays. Smaller angular sigmas spread the whitened points apart.
void BM_GoalDetectForest(benchmark::State& state) {
    occupancy::Config config;
    config.classifier = "forest";
    config.sigma_azimuth_deg = config.sigma_elevation_deg = 0.25;
    auto forest = occupancy::Forest::load(occupancy::forest_model_path(config));
    if (!forest) {
        state.SkipWithError(forest.error().message.c_str());
        return;
    }
    occupancy::Model model = goal_scene().model;
    model.forest = std::make_shared<const occupancy::Forest>(std::move(forest).value());
    goal_detect(state, model, config);
}

}  // namespace

BENCHMARK(BM_OctomapInsert)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_OursInsert)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_OursVisibility)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_OccupancyDetect)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK(BM_GoalOctomapInsert)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GoalOursInsert)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GoalBeamIndex)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GoalRaycast)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GoalDetect)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GoalDetectForest)->Arg(1)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_MAIN();
