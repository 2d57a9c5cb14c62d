#include "mapdiff/core/veil.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

namespace {

struct Ray {
    Eigen::Vector3f dir;  // unit
    float range;
};

// Cells of the grid over unit directions, packed 21 bits a coordinate (|coordinate| <= 1 / cell,
// far inside 2^20 for any allowed neighbour_deg).
std::uint64_t cell_key(const VoxelKey& k) {
    constexpr std::int32_t kBias = 1 << 20;
    auto part = [](std::int32_t v) { return static_cast<std::uint64_t>(v + kBias) & 0x1fffff; };
    return part(k.x) << 42 | part(k.y) << 21 | part(k.z);
}

// Whether the pair (a, b) veils: the line between them is within the angle of the nearer one's
// ray (cos_min = cos(min_angle)).
bool veils(const Ray& a, const Ray& b, float cos_min) {
    const Ray& near = a.range <= b.range ? a : b;
    const Ray& far = a.range <= b.range ? b : a;
    const Eigen::Vector3f seg = far.range * far.dir - near.range * near.dir;
    const float len = seg.norm();
    if (!(len > 1e-6f * far.range)) return false;  // the same point twice: no evidence
    return near.dir.dot(seg) > cos_min * len;
}

constexpr int kSupport = 2;  // neighbours on a common surface that keep a point (header)

}  // namespace

std::vector<std::uint8_t> veiled_points(std::span<const Eigen::Vector3f> points,
                                        std::span<const std::uint8_t> test,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads) {
    std::vector<std::uint8_t> out(points.size(), 0);
    if (std::none_of(test.begin(), test.end(), [](std::uint8_t t) { return t != 0; })) return out;

    constexpr double kDeg = std::numbers::pi / 180.0;
    // A chord of the unit sphere is shorter than its angle, so cells of the angle's size hold
    // every neighbour within the 27 cells around a ray.
    const auto cell = static_cast<float>(config.neighbour_deg * kDeg);
    const float inv_cell = 1.0f / cell;
    const auto cos_neighbour = static_cast<float>(std::cos(config.neighbour_deg * kDeg));
    const auto cos_min = static_cast<float>(std::cos(config.min_angle_deg * kDeg));

    std::vector<Ray> rays(points.size(), Ray{Eigen::Vector3f::Zero(), 0.0f});
    std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
    keyed.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!is_finite(points[i])) continue;
        const Eigen::Vector3f d = points[i] - sensor;
        const float r = d.norm();
        if (!(r > 0)) continue;
        rays[i] = {d / r, r};
        keyed.emplace_back(cell_key(voxel_key(rays[i].dir, inv_cell)),
                           static_cast<std::uint32_t>(i));
    }
    std::sort(keyed.begin(), keyed.end());
    // The points of a cell: a range of `keyed`, found by binary search.
    auto cell_range = [&](std::uint64_t key) {
        const auto lo = std::lower_bound(keyed.begin(), keyed.end(), std::pair{key, 0u});
        auto hi = lo;
        while (hi != keyed.end() && hi->first == key) ++hi;
        return std::pair{lo, hi};
    };

    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        std::vector<std::pair<float, std::uint32_t>> near;
        for (std::size_t i = begin; i < end; ++i) {
            if (!test[i] || !(rays[i].range > 0)) continue;
            const Ray& ri = rays[i];
            const VoxelKey c = voxel_key(ri.dir, inv_cell);
            // The nearest neighbours by angle, ties by index: farther ones judge too coarsely
            // (a mixed pixel near the far surface would find support on it).
            near.clear();
            for (int dx = -1; dx <= 1; ++dx)
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dz = -1; dz <= 1; ++dz) {
                        const auto [lo, hi] = cell_range(cell_key(c + VoxelKey{dx, dy, dz}));
                        for (auto s = lo; s != hi; ++s) {
                            const float dot = ri.dir.dot(rays[s->second].dir);
                            if (s->second != i && dot >= cos_neighbour)
                                near.emplace_back(-dot, s->second);
                        }
                    }
            const std::size_t used =
                std::min(near.size(), static_cast<std::size_t>(config.neighbours));
            std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(used),
                              near.end());
            bool veiling = false;
            int support = 0;
            for (std::size_t k = 0; k < used; ++k) {
                if (veils(ri, rays[near[k].second], cos_min))
                    veiling = true;
                else
                    ++support;
            }
            out[i] = veiling && support < kSupport;
        }
    });
    return out;
}

std::vector<std::uint8_t> veiled_points(std::span<const Eigen::Vector3f> points,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads) {
    const std::vector<std::uint8_t> all(points.size(), 1);
    return veiled_points(points, all, sensor, config, threads);
}

std::vector<Eigen::Vector3f> without_flagged(std::span<const Eigen::Vector3f> points,
                                             std::span<const std::uint8_t> flagged) {
    std::vector<Eigen::Vector3f> kept(points.begin(), points.end());
    for (std::size_t i = 0; i < flagged.size(); ++i)
        if (flagged[i])
            kept[i] = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
    return kept;
}

}  // namespace mapdiff
