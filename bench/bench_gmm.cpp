// gmm-sdp on the paper's sizes (Silva Filho et al., Tables I and II: about 80k points per cloud):
// building the split-EM mixture of an 80k-point reference and detecting on an 80k-point scan, on
// one thread (RunContext::threads = 1). Goals (issue 5): build under 1 s, detect under 5 ms;
// the paper reports 2.4 to 10.8 s and 0.01 to 0.29 s on an i7 at 3.4 GHz.
//
// The clouds are the simulated office (`mapdiff simulate --scenario office`, seed 1): its
// reference (about 86k points) and the first scan (the person), put in the world frame with its
// true pose. Detection is the scan side only (removed=false), as in the paper's tables; the
// removed side models the scan as well and costs about one build more.
//
// The argument is tile_size_m in mm: 0 fits one mixture (the default, as the paper), 2000 runs
// split-EM per 2 m column (gmm_tiles.hpp). Detection uses the model's index, built with it.
//
// The merged reference has no sensor, so those cases run no veil filter. BM_GmmBuildFromStation
// gives the build the station (reference_origin), so that the veil filter runs and the fit
// leaves its mixed pixels out; its argument is veil_grow (0 / 1). BM_GrownVeil times
// core/veil.hpp's grown_veil alone on the reference and the filter's flags (its direct cost;
// the build's also changes with the mixture split-EM then finds). BM_GmmBuildRank builds the
// merged reference with split_by_mass off (0) and on (1).

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "mapdiff/core/transform.hpp"
#include "mapdiff/core/veil.hpp"
#include "mapdiff/methods/gmm_sdp.hpp"
#include "mapdiff/sim/scenario.hpp"

namespace {

using namespace mapdiff;

struct Office {
    PointCloud reference, scan;
    Eigen::Vector3d station = Eigen::Vector3d::Zero();  // the reference's sensor (world)
};

const Office& office() {
    static const Office o = [] {
        auto sim = sim::simulate_scenario("office", 1, {}, {});
        if (!sim) {
            std::fprintf(stderr, "bench_gmm: %s\n", sim.error().message.c_str());
            std::abort();
        }
        Office out;
        out.reference = sim->reference;
        out.station = sim->stations.front().translation();
        out.scan = transform_to_origin(sim->scans[0].cloud, sim->scans[0].true_pose,
                                       sim->reference.origin);
        return out;
    }();
    return o;
}

gmm_sdp::Config config_of(const benchmark::State& state) {
    gmm_sdp::Config config;
    config.tile_size_m = static_cast<double>(state.range(0)) / 1000;
    config.removed = false;
    return config;
}

// Times gmm_sdp::build of the office reference on one thread, with the last model's sizes as
// counters.
void time_build(benchmark::State& state, const gmm_sdp::Config& config) {
    RunContext one;
    one.threads = 1;
    std::size_t components = 0, em_points = 0;
    int em_iterations = 0;
    for (auto _ : state) {
        auto model = gmm_sdp::build(office().reference, config, one);
        if (!model) {
            state.SkipWithError(model.error().message.c_str());
            break;
        }
        components = model->mixture.size();
        em_points = model->em_points;
        em_iterations = model->em_iterations;
        benchmark::DoNotOptimize(model);
    }
    state.counters["points"] = static_cast<double>(office().reference.size());
    state.counters["em_points"] = static_cast<double>(em_points);
    state.counters["components"] = static_cast<double>(components);
    state.counters["em_iterations"] = em_iterations;
}

void BM_GmmBuild(benchmark::State& state) {
    time_build(state, config_of(state));
}

void BM_GmmDetect(benchmark::State& state) {
    const gmm_sdp::Config config = config_of(state);
    RunContext one;
    one.threads = 1;
    auto model = gmm_sdp::build(office().reference, config, one);
    if (!model) {
        state.SkipWithError(model.error().message.c_str());
        return;
    }
    std::size_t changed = 0;
    for (auto _ : state) {
        auto result = gmm_sdp::detect(*model, office().scan, config, one);
        if (!result) {
            state.SkipWithError(result.error().message.c_str());
            break;
        }
        changed = result->scan_changed_count();
        benchmark::DoNotOptimize(result);
    }
    state.counters["components"] = static_cast<double>(model->mixture.size());
    state.counters["scan_new"] = static_cast<double>(changed);
    state.counters["points"] = static_cast<double>(office().scan.size());
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(office().scan.size()));
}

void BM_GmmBuildFromStation(benchmark::State& state) {
    gmm_sdp::Config config;
    config.removed = false;
    config.veil_grow = state.range(0) != 0;
    const Eigen::Vector3d& s = office().station;
    config.reference_origin =
        std::to_string(s.x()) + " " + std::to_string(s.y()) + " " + std::to_string(s.z());
    time_build(state, config);
}

// The merged reference with split_by_mass set to the argument (0: split-EM ranks by the
// per-point entropy gap, as the paper and the default; 1: by points times gap).
void BM_GmmBuildRank(benchmark::State& state) {
    gmm_sdp::Config config;
    config.removed = false;
    config.split_by_mass = state.range(0) != 0;
    time_build(state, config);
}

void BM_GrownVeil(benchmark::State& state) {
    const PointCloud& r = office().reference;
    const Eigen::Vector3f sensor = (office().station - r.origin).cast<float>();
    const std::vector<std::uint8_t> veiled = veiled_points(r.points, sensor, VeilConfig{}, 1);
    std::size_t grown = 0;
    for (auto _ : state) {
        const std::vector<std::uint8_t> g =
            grown_veil(r.points, veiled, VeilConfig{}.neighbours, 1);
        grown = static_cast<std::size_t>(std::count(g.begin(), g.end(), 1));
        benchmark::DoNotOptimize(g);
    }
    state.counters["veiled"] = static_cast<double>(std::count(veiled.begin(), veiled.end(), 1));
    state.counters["grown"] = static_cast<double>(grown);
}

BENCHMARK(BM_GmmBuild)->Arg(0)->Arg(2000)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_GmmDetect)->Arg(0)->Arg(2000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_GmmBuildFromStation)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_GmmBuildRank)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK(BM_GrownVeil)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
