// c2c, xor and xor-overlap through the registry (make_detector, build, detect), at 100k and 1M
// points of the synthetic room with one box removed and one added. Build and detect are timed
// separately because a model is built once per reference and reused for many scans.

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>

#include "bench_scene.hpp"
#include "mapdiff/methods/registry.hpp"

namespace {

using namespace mapdiff;

const char* const kMethods[] = {"c2c", "xor", "xor-overlap"};

std::unique_ptr<Detector> detector_for(const benchmark::State& state) {
    // range(2) == 0: the scan side only (what Open3D and PCL compute); 1: both sides.
    const Settings settings{{"removed", state.range(2) ? "true" : "false"}};
    auto detector = make_detector(kMethods[state.range(0)], settings);
    if (!detector) {
        std::fprintf(stderr, "bench_baselines: %s\n", detector.error().message.c_str());
        std::abort();
    }
    return std::move(detector).value();
}

void BM_Build(benchmark::State& state) {
    const auto& scene = bench::cached_scene(static_cast<std::size_t>(state.range(1)));
    const auto detector = detector_for(state);
    for (auto _ : state) {
        auto model = detector->build(scene.reference, {});
        if (!model) state.SkipWithError(model.error().message.c_str());
        benchmark::DoNotOptimize(model);
    }
    state.SetLabel(kMethods[state.range(0)]);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scene.reference.size()));
}

void BM_Detect(benchmark::State& state) {
    const auto& scene = bench::cached_scene(static_cast<std::size_t>(state.range(1)));
    const auto detector = detector_for(state);
    auto model = detector->build(scene.reference, {});
    if (!model) {
        state.SkipWithError(model.error().message.c_str());
        return;
    }
    std::size_t changed = 0;
    for (auto _ : state) {
        auto result = detector->detect(**model, scene.scan, {});
        if (!result) {
            state.SkipWithError(result.error().message.c_str());
            break;
        }
        changed = 0;
        for (std::uint8_t c : result->scan_change) changed += c;
        benchmark::DoNotOptimize(result);
    }
    state.SetLabel(kMethods[state.range(0)]);
    state.counters["scan_new"] = static_cast<double>(changed);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scene.scan.size()));
}

void cases(benchmark::internal::Benchmark* b, std::initializer_list<int> removed_values) {
    b->ArgNames({"method", "points", "removed"});
    for (int method = 0; method < 3; ++method)
        for (int points : {100'000, 1'000'000})
            for (int removed : removed_values) b->Args({method, points, removed});
    b->Unit(benchmark::kMillisecond);
    b->UseRealTime();  // the methods run on TBB worker threads
}

// The model does not depend on `removed`.
BENCHMARK(BM_Build)->Apply([](auto* b) { cases(b, {0}); });
BENCHMARK(BM_Detect)->Apply([](auto* b) { cases(b, {0, 1}); });

}  // namespace

BENCHMARK_MAIN();
