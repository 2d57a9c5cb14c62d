// Change mapping over a long sortie (ChangeTracker::add, the path of `mapdiff sequence` and
// mapdiff_node): the time of one scan after N scans of a synthetic stream of dynamic clusters,
// N from 1k to 100k. Two drives: "street" (the robot never comes back, 1.5 m a scan along a
// straight road) and "patrol" (a 300 m loop driven again and again, 200 scans a lap, so every
// place is seen again each lap). Each scan has the changes within 20 m (60 objects over the
// loop or every 5 m of road, half appearing, half gone, each seen with probability 0.6, its
// faces jittered by 3 cm, score 0.3 to 1) and 8 false clusters (0.1 to 0.8 m, score 0 to 0.6),
// 30 to 300 members each: about 12 clusters a scan, as the forest's 11 dynamic clusters per
// scan on the simulated plant (docs/reproduction.md). Counters: clusters in the map, member
// points kept. The timed scans are in a noinline function for callgrind's --toggle-collect.

#include <benchmark/benchmark.h>

#include <cmath>
#include <random>

#include "mapdiff/methods/change_tracker.hpp"

namespace {

using namespace mapdiff;

struct Stream {
    bool patrol = true;
    std::mt19937 rng{7};
    std::vector<Eigen::Vector3f> lo, size;  // the real changes (patrol: fixed; street: by 5 m)
    std::vector<bool> appeared;
    std::size_t scan = 0;
    // The model's occupied voxel centres that disappearing members index, shared with every
    // result as occupancy shares them (their places do not matter here).
    std::shared_ptr<const std::vector<Eigen::Vector3f>> centres =
        std::make_shared<const std::vector<Eigen::Vector3f>>(1 << 20, Eigen::Vector3f::Zero());

    explicit Stream(bool p) : patrol(p) {
        std::uniform_real_distribution<float> u(0.f, 1.f);
        for (int i = 0; patrol && i < 60; ++i) {
            const Eigen::Vector2f at = loop_point(300.f * u(rng));
            lo.emplace_back(at.x() + 4.f * u(rng) - 2.f, at.y() + 4.f * u(rng) - 2.f, 0.f);
            size.emplace_back(0.3f + 1.2f * u(rng), 0.3f + 1.2f * u(rng), 0.3f + 1.2f * u(rng));
            appeared.push_back(i % 2 == 0);
        }
    }
    // A 100 m x 50 m rectangle, s metres along it.
    static Eigen::Vector2f loop_point(float s) {
        s = std::fmod(s, 300.f);
        if (s < 100.f) return {s, 0.f};
        if (s < 150.f) return {100.f, s - 100.f};
        if (s < 250.f) return {250.f - s, 50.f};
        return {0.f, 300.f - s};
    }
    Eigen::Vector2f robot() const {
        const float s = 1.5f * static_cast<float>(scan);
        return patrol ? loop_point(s) : Eigen::Vector2f(s, 0.f);
    }
};

struct ScanData {
    ChangeResult result;
    PointCloud aligned;
};

ScanData next_scan(Stream& s) {
    std::uniform_real_distribution<float> u(0.f, 1.f);
    std::normal_distribution<float> jitter(0.f, 0.03f);
    ScanData d;
    const Eigen::Vector2f at = s.robot();
    auto add = [&](const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, bool appeared,
                   float score) {
        Cluster c;
        c.appeared = appeared;
        c.dynamic = true;
        c.score = score;
        c.box_min = lo;
        c.box_max = hi;
        c.num_points = static_cast<std::uint32_t>(30 + 270 * u(s.rng));
        for (std::uint32_t k = 0; k < c.num_points; ++k) {
            // Drawn for both kinds, so the stream is the one bench_change_map gave before the
            // disappearing members became indices (the figures in docs/benchmarks.md).
            const Eigen::Vector3f p = Eigen::Vector3f(u(s.rng), u(s.rng), u(s.rng));
            if (!appeared) {
                c.members.push_back(
                    static_cast<std::uint32_t>((s.scan * 7919 + k) % s.centres->size()));
                continue;
            }
            c.members.push_back(static_cast<std::uint32_t>(d.aligned.points.size()));
            d.aligned.points.push_back(lo + p.cwiseProduct(hi - lo));
        }
        d.result.clusters.push_back(std::move(c));
    };
    auto seen = [&](const Eigen::Vector3f& lo, const Eigen::Vector3f& size, bool appeared) {
        if ((lo.head<2>() - at).norm() > 20.f || u(s.rng) > 0.6f) return;
        const Eigen::Vector3f a(jitter(s.rng), jitter(s.rng), jitter(s.rng));
        const Eigen::Vector3f b(jitter(s.rng), jitter(s.rng), jitter(s.rng));
        add(lo + a, lo + size + b, appeared, 0.3f + 0.7f * u(s.rng));
    };
    if (s.patrol) {
        for (std::size_t i = 0; i < s.lo.size(); ++i) seen(s.lo[i], s.size[i], s.appeared[i]);
    } else {
        // A change every 5 m of road, its size and side drawn from its index alone.
        for (long k = std::lround(at.x() / 5.f) - 4; k <= std::lround(at.x() / 5.f) + 4; ++k) {
            if (k < 0) continue;
            std::mt19937 obj(static_cast<std::uint32_t>(k));
            std::uniform_real_distribution<float> v(0.f, 1.f);
            const Eigen::Vector3f lo(5.f * k, v(obj) < 0.5f ? -4.f : 3.f, 0.f);
            const Eigen::Vector3f size(0.3f + 1.2f * v(obj), 0.3f + 1.2f * v(obj),
                                       0.3f + 1.2f * v(obj));
            seen(lo, size, k % 2 == 0);
        }
    }
    for (int f = 0; f < 8; ++f) {
        const float r = 20.f * std::sqrt(u(s.rng)), t = 6.2831853f * u(s.rng);
        const Eigen::Vector3f lo(at.x() + r * std::cos(t), at.y() + r * std::sin(t),
                                 3.f * u(s.rng));
        const Eigen::Vector3f size(0.1f + 0.7f * u(s.rng), 0.1f + 0.7f * u(s.rng),
                                   0.1f + 0.7f * u(s.rng));
        add(lo, lo + size, u(s.rng) < 0.5f, 0.6f * u(s.rng));
    }
    d.result.reference_points = SharedPoints(s.centres);
    d.aligned.width = static_cast<std::uint32_t>(d.aligned.points.size());
    ++s.scan;
    return d;
}

// The scans to time, made before the clock starts.
std::vector<ScanData> next_scans(Stream& s, std::size_t count) {
    std::vector<ScanData> out;
    for (std::size_t k = 0; k < count; ++k) out.push_back(next_scan(s));
    return out;
}

[[gnu::noinline]] std::size_t timed_scans(ChangeTracker& t, const std::vector<ScanData>& scans) {
    std::size_t confirmed = 0;
    for (const ScanData& d : scans) confirmed += t.add(d.result, d.aligned).size();
    return confirmed;
}

void BM_ChangeTrackerAfter(benchmark::State& state, bool patrol, int retire_after_scans) {
    const auto before = static_cast<std::size_t>(state.range(0));
    constexpr std::size_t kTimed = 100;
    std::size_t clusters = 0, members = 0, member_bytes = 0, retired = 0;
    change_map::Config config;
    config.retire_after_scans = retire_after_scans;
    for (auto _ : state) {
        state.PauseTiming();
        Stream s(patrol);
        ChangeTracker tracker(config, Eigen::Vector3d::Zero());
        for (std::size_t k = 0; k < before; ++k) {
            const ScanData d = next_scan(s);
            tracker.add(d.result, d.aligned);
        }
        const std::vector<ScanData> scans = next_scans(s, kTimed);
        state.ResumeTiming();
        benchmark::DoNotOptimize(timed_scans(tracker, scans));
        state.PauseTiming();
        clusters = tracker.map().clusters.size();
        members = tracker.member_points() + tracker.member_indices();
        member_bytes = 12 * tracker.member_points() + 4 * tracker.member_indices();
        retired = tracker.map().retired_total;
        state.ResumeTiming();
    }
    state.counters["per_scan"] = benchmark::Counter(
        static_cast<double>(kTimed),
        benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
    state.counters["clusters"] = static_cast<double>(clusters);
    state.counters["members"] = static_cast<double>(members);
    state.counters["member_MB"] = static_cast<double>(member_bytes) * 1e-6;
    state.counters["retired"] = static_cast<double>(retired);
}

}  // namespace

// Patrol time grows with the laps (every sighting of an object overlaps all its earlier ones),
// so its longest run is 30k scans.
BENCHMARK_CAPTURE(BM_ChangeTrackerAfter, street, false, 0)
    ->Arg(1000)
    ->Arg(3000)
    ->Arg(10000)
    ->Arg(30000)
    ->Arg(100000)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ChangeTrackerAfter, patrol, true, 0)
    ->Arg(1000)
    ->Arg(3000)
    ->Arg(10000)
    ->Arg(30000)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);
// Retiring candidates not overlapped for 50 scans (change_map::Config::retire_after_scans).
BENCHMARK_CAPTURE(BM_ChangeTrackerAfter, street_retire50, false, 50)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(100000)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_ChangeTrackerAfter, patrol_retire50, true, 50)
    ->Arg(1000)
    ->Arg(10000)
    ->Arg(30000)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
