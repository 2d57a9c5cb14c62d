// VoxelMap insertion (point counts per voxel, as xor builds them) and voxel_downsample, at 100k and
// 1M points of the synthetic room, for a fine and a coarse voxel.

#include <benchmark/benchmark.h>

#include "bench_scene.hpp"
#include "mapdiff/core/downsample.hpp"
#include "mapdiff/core/voxel.hpp"

namespace {

using namespace mapdiff;

double voxel_size(const benchmark::State& state) {
    return static_cast<double>(state.range(1)) / 100.0;  // centimetres in the argument
}

void BM_VoxelMapInsert(benchmark::State& state) {
    const PointCloud& cloud =
        bench::cached_scene(static_cast<std::size_t>(state.range(0))).reference;
    std::size_t voxels = 0;
    for (auto _ : state) {
        VoxelMap<std::uint32_t> grid(voxel_size(state));
        for (const auto& p : cloud.points) ++grid[grid.key_of(p)];
        voxels = grid.size();
        benchmark::DoNotOptimize(grid);
    }
    state.counters["voxels"] = static_cast<double>(voxels);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(cloud.size()));
}

void BM_VoxelMapLookup(benchmark::State& state) {
    const auto& scene = bench::cached_scene(static_cast<std::size_t>(state.range(0)));
    VoxelMap<std::uint32_t> grid(voxel_size(state));
    for (const auto& p : scene.reference.points) ++grid[grid.key_of(p)];
    for (auto _ : state) {
        std::size_t hits = 0;
        for (const auto& p : scene.scan.points) hits += grid.contains(grid.key_of(p));
        benchmark::DoNotOptimize(hits);
    }
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(scene.scan.size()));
}

void BM_VoxelDownsample(benchmark::State& state) {
    const PointCloud& cloud =
        bench::cached_scene(static_cast<std::size_t>(state.range(0))).reference;
    std::size_t kept = 0;
    for (auto _ : state) {
        PointCloud down = voxel_downsample(cloud, voxel_size(state));
        kept = down.size();
        benchmark::DoNotOptimize(down);
    }
    state.counters["kept"] = static_cast<double>(kept);
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(cloud.size()));
}

void sizes(benchmark::internal::Benchmark* b) {
    b->ArgNames({"points", "voxel_cm"});
    for (int points : {100'000, 1'000'000})
        for (int cm : {5, 20}) b->Args({points, cm});
    b->Unit(benchmark::kMillisecond);
}

BENCHMARK(BM_VoxelMapInsert)->Apply(sizes);
BENCHMARK(BM_VoxelMapLookup)->Apply(sizes);
BENCHMARK(BM_VoxelDownsample)->Apply(sizes);

}  // namespace

BENCHMARK_MAIN();
