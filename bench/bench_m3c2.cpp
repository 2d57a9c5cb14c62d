// m3c2 at 1M core points (every point of epoch 2) on two 1M-point epochs: a 500 x 500 m gently
// curved terrain at 4 points/m2 with 2 cm noise, epoch 2 raised 5 cm and a 20 x 20 m block 1 m.
// Parameters as a survey would pick them at that density: normal radius 1.5 m (about 28
// points), cylinder radius 1 m (about 12 points per epoch), half length 3 m. Build (epoch 1's
// index, once per reference) and detect are timed separately; items/s is core points per second.

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "mapdiff/methods/m3c2.hpp"

namespace {

using namespace mapdiff;

PointCloud terrain(std::size_t n, float raise, std::uint32_t seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(0.0f, 500.0f);
    std::normal_distribution<float> noise(0.0f, 0.02f);
    PointCloud c;
    c.origin = {500000.0, 4100000.0, 100.0};  // UTM-size, as survey files are
    c.points.resize(n);
    for (auto& p : c.points) {
        const float x = u(rng), y = u(rng);
        const bool block = x > 240 && x < 260 && y > 240 && y < 260;
        p = {x, y,
             5.0f * std::sin(x / 80.0f) * std::cos(y / 60.0f) + raise * (block ? 20.0f : 1.0f) +
                 noise(rng)};
    }
    c.width = static_cast<std::uint32_t>(n);
    return c;
}

struct Pair {
    PointCloud epoch1 = terrain(1000000, 0.0f, 1);
    PointCloud epoch2 = terrain(1000000, 0.05f, 2);
};
const Pair& pair() {
    static const Pair p;
    return p;
}

m3c2::Config config() {
    m3c2::Config c;
    c.normal_radius_m = 1.5;
    c.cylinder_radius_m = 1.0;
    c.cylinder_half_length_m = 3.0;
    return c;
}

void BM_M3C2Build(benchmark::State& state) {
    RunContext ctx;
    ctx.threads = static_cast<int>(state.range(0));
    for (auto _ : state) {
        auto model = m3c2::build(pair().epoch1, config(), ctx);
        benchmark::DoNotOptimize(model);
    }
    state.SetItemsProcessed(state.iterations() * 1000000);
}
BENCHMARK(BM_M3C2Build)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_M3C2Detect(benchmark::State& state) {
    RunContext ctx;
    ctx.threads = static_cast<int>(state.range(0));
    auto model = m3c2::build(pair().epoch1, config(), ctx);
    if (!model) {
        std::fprintf(stderr, "bench_m3c2: %s\n", model.error().message.c_str());
        std::abort();
    }
    std::size_t significant = 0;
    for (auto _ : state) {
        auto result = m3c2::detect(*model, pair().epoch2, config(), ctx);
        significant = result ? result->scan_changed_count() : 0;
        benchmark::DoNotOptimize(result);
    }
    state.counters["significant"] = static_cast<double>(significant);
    state.SetItemsProcessed(state.iterations() * 1000000);
}
BENCHMARK(BM_M3C2Detect)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
