#pragma once
// Counter-based random numbers for the simulator. Every ray draws from its own small generator
// seeded by (scenario seed, stream, ray index), so results do not depend on the thread count or
// on the order rays are processed, and the sequence is the same on every platform (splitmix64
// and Box-Muller are written out here; std::normal_distribution is implementation-defined).

#include <cmath>
#include <cstdint>
#include <numbers>

namespace mapdiff::sim {

// One step of splitmix64 (Steele, Lea, Flood 2014): a bijective 64-bit mix.
constexpr std::uint64_t mix64(std::uint64_t z) {
    z += 0x9e3779b97f4a7c15ull;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}

// A seed for a sub-stream: distinct (seed, a, b) give unrelated streams.
constexpr std::uint64_t stream_seed(std::uint64_t seed, std::uint64_t a, std::uint64_t b = 0) {
    return mix64(mix64(mix64(seed) ^ a) ^ (b * 0xd1b54a32d192ed03ull));
}

class Rng {
  public:
    explicit Rng(std::uint64_t seed) : state_(seed) {}

    std::uint64_t next() {
        state_ += 0x9e3779b97f4a7c15ull;
        std::uint64_t z = state_;
        z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
        z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
        return z ^ (z >> 31);
    }
    // Uniform in [0, 1), 53 bits.
    double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }
    double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
    bool bernoulli(double p) { return uniform() < p; }
    // Standard normal by Box-Muller; the second value is discarded so that each call consumes
    // a fixed two draws.
    double normal() {
        const double u1 = 1.0 - uniform();  // (0, 1]: log is finite
        const double u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
    }
    double normal(double sigma) { return sigma * normal(); }

  private:
    std::uint64_t state_;
};

}  // namespace mapdiff::sim
