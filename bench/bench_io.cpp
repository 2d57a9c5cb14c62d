// Reading and writing PCD (binary, binary_compressed), PLY (binary) and LAS from and to memory, at
// 100k and 1M points of a synthetic scan with an intensity field.

#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>

#include "bench_scene.hpp"
#include "mapdiff/io/cloud_io.hpp"

namespace {

using namespace mapdiff;

enum Codec { PcdBinary, PcdCompressed, PlyBinary, Las };

const PointCloud& cloud_with_intensity(std::size_t points) {
    static std::map<std::size_t, PointCloud> clouds;
    auto it = clouds.find(points);
    if (it != clouds.end()) return it->second;
    PointCloud cloud = bench::cached_scene(points).reference;
    // A smooth intensity, as real scans carry one; constant data would flatter the LZF codec.
    auto intensity = cloud.add_field("intensity", ScalarType::Float32).as<float>();
    for (std::size_t i = 0; i < cloud.size(); ++i)
        intensity[i] = 100.0f + 50.0f * std::sin(cloud.points[i].x()) * cloud.points[i].z();
    return clouds.emplace(points, std::move(cloud)).first->second;
}

Expected<std::string> encode(const PointCloud& cloud, Codec codec) {
    switch (codec) {
        case PcdBinary:
            return io::encode_pcd(cloud, io::Encoding::Binary);
        case PcdCompressed:
            return io::encode_pcd(cloud, io::Encoding::BinaryCompressed);
        case PlyBinary:
            return io::encode_ply(cloud, io::Encoding::Binary);
        case Las:
            return io::encode_las(cloud);
    }
    return make_error("unknown codec");
}

Expected<PointCloud> parse(std::string_view data, Codec codec) {
    switch (codec) {
        case PcdBinary:
        case PcdCompressed:
            return io::parse_pcd(data, "bench.pcd");
        case PlyBinary:
            return io::parse_ply(data, "bench.ply");
        case Las:
            return io::parse_las(data, "bench.las");
    }
    return make_error("unknown codec");
}

// Aborts the whole run: a benchmark of a failing codec would time the error path.
template <class T>
const T& must(const Expected<T>& e) {
    if (!e) {
        std::fprintf(stderr, "bench_io: %s\n", e.error().message.c_str());
        std::abort();
    }
    return *e;
}

void BM_Encode(benchmark::State& state) {
    const auto codec = static_cast<Codec>(state.range(0));
    const PointCloud& cloud = cloud_with_intensity(static_cast<std::size_t>(state.range(1)));
    std::size_t bytes = 0;
    for (auto _ : state) {
        auto data = encode(cloud, codec);
        bytes = must(data).size();
        benchmark::DoNotOptimize(data);
    }
    state.counters["points"] = static_cast<double>(cloud.size());
    state.counters["file_MB"] = static_cast<double>(bytes) / 1e6;
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(cloud.size()));
    state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(bytes));
}

void BM_Parse(benchmark::State& state) {
    const auto codec = static_cast<Codec>(state.range(0));
    const PointCloud& cloud = cloud_with_intensity(static_cast<std::size_t>(state.range(1)));
    const std::string data = must(encode(cloud, codec));
    for (auto _ : state) {
        auto parsed = parse(data, codec);
        if (must(parsed).size() != cloud.size()) state.SkipWithError("point count differs");
        benchmark::DoNotOptimize(parsed);
    }
    state.counters["points"] = static_cast<double>(cloud.size());
    state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(cloud.size()));
    state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(data.size()));
}

void codecs(benchmark::internal::Benchmark* b) {
    b->ArgNames({"codec", "points"});
    for (int codec : {PcdBinary, PcdCompressed, PlyBinary, Las})
        for (int points : {100'000, 1'000'000}) b->Args({codec, points});
    b->Unit(benchmark::kMillisecond);
}

BENCHMARK(BM_Encode)->Apply(codecs);
BENCHMARK(BM_Parse)->Apply(codecs);

}  // namespace

BENCHMARK_MAIN();
