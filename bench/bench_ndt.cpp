// ndt-class, ndt-sdp and ndt-l2 on a Kinect-v2-size frame (512 x 424 = 217,088 points) against a
// model built once from a 1M-point reference of the synthetic room, on one thread
// (RunContext::threads = 1). Katsura et al. 2019 report 20.4 ms for ndt-class and 570 ms for
// 3D-NDT on such frames (i7, 3.4 GHz). Detect includes the frame's voxelisation.

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>

#include "bench_scene.hpp"
#include "mapdiff/methods/registry.hpp"

namespace {

using namespace mapdiff;

const char* const kMethods[] = {"ndt-class", "ndt-sdp", "ndt-l2"};
constexpr std::size_t kFramePoints = 512 * 424;

// The reference at 1M points, and the scan epoch at Kinect-frame size.
const PointCloud& reference() {
    return bench::cached_scene(1'000'000).reference;
}
const PointCloud& frame() {
    return bench::cached_scene(kFramePoints).scan;
}

void BM_NdtDetect(benchmark::State& state) {
    const Settings settings{{"removed", state.range(1) ? "true" : "false"}};
    auto detector = make_detector(kMethods[state.range(0)], settings);
    if (!detector) {
        std::fprintf(stderr, "bench_ndt: %s\n", detector.error().message.c_str());
        std::abort();
    }
    RunContext one;
    one.threads = 1;
    auto model = (*detector)->build(reference(), one);
    if (!model) {
        state.SkipWithError(model.error().message.c_str());
        return;
    }
    const PointCloud& scan = frame();
    std::size_t changed = 0;
    for (auto _ : state) {
        auto result = (*detector)->detect(**model, scan, one);
        if (!result) {
            state.SkipWithError(result.error().message.c_str());
            break;
        }
        changed = result->scan_changed_count();
        benchmark::DoNotOptimize(result);
    }
    state.SetLabel(kMethods[state.range(0)]);
    state.counters["scan_new"] = static_cast<double>(changed);
    state.counters["points"] = static_cast<double>(scan.size());
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scan.size()));
}

void BM_NdtBuild(benchmark::State& state) {
    auto detector = make_detector(kMethods[state.range(0)], {});
    if (!detector) std::abort();
    RunContext one;
    one.threads = 1;
    for (auto _ : state) {
        auto model = (*detector)->build(reference(), one);
        benchmark::DoNotOptimize(model);
    }
    state.SetLabel(kMethods[state.range(0)]);
}

BENCHMARK(BM_NdtDetect)
    ->ArgNames({"method", "removed"})
    ->ArgsProduct({{0, 1, 2}, {0, 1}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NdtBuild)->ArgNames({"method"})->DenseRange(0, 2)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
