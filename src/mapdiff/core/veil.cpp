#include "mapdiff/core/veil.hpp"

#include <tsl/hopscotch_set.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/core/kdtree.hpp"
#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

namespace {

struct Ray {
    Eigen::Vector3f dir;  // unit
    float range;
};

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

// Packed cell keys hashed with splitmix64's finaliser: the plain identity put whole rows of
// cells in one bucket run.
struct CellHash {
    std::size_t operator()(std::uint64_t k) const {
        k = (k ^ (k >> 30)) * 0xbf58476d1ce4e5b9ULL;
        k = (k ^ (k >> 27)) * 0x94d049bb133111ebULL;
        return static_cast<std::size_t>(k ^ (k >> 31));
    }
};
using CellSet = tsl::hopscotch_set<std::uint64_t, CellHash>;

constexpr int kSupport = 2;  // neighbours on a common surface that keep a point (header)

// Every finite point's ray, in a grid over unit directions, and the test of the header on it.
class RayGrid {
  public:
    // Only the points whose cell lies within `reach` cells (each axis) of a cell holding a
    // point of `around` are filed: judging a point reads the 27 cells around its own, so with
    // reach 1 (2 to judge its neighbours too) every judgement of a point of `around` is the
    // one over the whole grid, cell contents and order included. A detect tests a few
    // thousand candidates of a 100k-point scan: sorting every ray was most of the stage.
    // An empty `around`, or one that flags every point (a reference scan's filter), files every
    // point without the cells' set.
    RayGrid(std::span<const Eigen::Vector3f> points,
            const Eigen::Vector3f& sensor,
            const VeilConfig& config,
            std::span<const std::uint8_t> around = {},
            int reach = 1)
        : rays_(points.size(), Ray{Eigen::Vector3f::Zero(), 0.0f}), config_(config) {
        constexpr double kDeg = std::numbers::pi / 180.0;
        // A chord of the unit sphere is shorter than its angle, so cells of the angle's size
        // hold every neighbour within the 27 cells around a ray.
        inv_cell_ = static_cast<float>(1.0 / (config.neighbour_deg * kDeg));
        cos_neighbour_ = static_cast<float>(std::cos(config.neighbour_deg * kDeg));
        cos_min_ = static_cast<float>(std::cos(config.min_angle_deg * kDeg));
        for (std::size_t i = 0; i < points.size(); ++i) {
            if (!is_finite(points[i])) continue;
            const Eigen::Vector3f d = points[i] - sensor;
            const float r = d.norm();
            if (r > 0) rays_[i] = {d / r, r};
        }
        const bool all =
            std::all_of(around.begin(), around.end(), [](std::uint8_t t) { return t; });
        const CellSet near = all ? CellSet{} : cells_around(around, reach);
        keyed_.reserve(all ? points.size() : near.size());
        for (std::size_t i = 0; i < points.size(); ++i) {
            if (!has_ray(i)) continue;
            const std::uint64_t key = packed_key21(voxel_key(rays_[i].dir, inv_cell_));
            if (all || near.count(key)) keyed_.emplace_back(key, std::uint32_t(i));
        }
        std::sort(keyed_.begin(), keyed_.end());
    }

    // The points of a cell: a range of `keyed_`, found by binary search.
    auto cell_range(std::uint64_t key) const {
        const auto lo = std::lower_bound(keyed_.begin(), keyed_.end(), std::pair{key, 0u});
        auto hi = lo;
        while (hi != keyed_.end() && hi->first == key) ++hi;
        return std::pair{lo, hi};
    }

    bool has_ray(std::size_t i) const { return rays_[i].range > 0; }
    float range(std::size_t i) const { return rays_[i].range; }

    // Judges point i (which has a ray) by its nearest neighbours: whether it is veiled, and the
    // neighbours it veils with into `partners` (scratch `near`).
    bool judge(std::size_t i,
               std::vector<std::pair<float, std::uint32_t>>& near,
               std::vector<std::uint32_t>* partners = nullptr) const {
        const Ray& ri = rays_[i];
        const VoxelKey c = voxel_key(ri.dir, inv_cell_);
        // The nearest neighbours by angle, ties by index: farther ones judge too coarsely (a
        // mixed pixel near the far surface would find support on it).
        near.clear();
        for (int dx = -1; dx <= 1; ++dx)
            for (int dy = -1; dy <= 1; ++dy)
                for (int dz = -1; dz <= 1; ++dz) {
                    const auto [lo, hi] = cell_range(packed_key21(c + VoxelKey{dx, dy, dz}));
                    for (auto s = lo; s != hi; ++s) {
                        const float dot = ri.dir.dot(rays_[s->second].dir);
                        if (s->second != i && dot >= cos_neighbour_)
                            near.emplace_back(-dot, s->second);
                    }
                }
        const std::size_t used =
            std::min(near.size(), static_cast<std::size_t>(config_.neighbours));
        std::partial_sort(near.begin(), near.begin() + static_cast<std::ptrdiff_t>(used),
                          near.end());
        if (partners) partners->clear();
        bool veiling = false;
        int support = 0;
        for (std::size_t k = 0; k < used; ++k) {
            if (veils(ri, rays_[near[k].second], cos_min_)) {
                veiling = true;
                if (partners) partners->push_back(near[k].second);
            } else {
                ++support;
            }
        }
        return veiling && support < kSupport;
    }

  private:
    // The cells within `reach` of the cells of the points flagged in `around`.
    CellSet cells_around(std::span<const std::uint8_t> around, int reach) const {
        CellSet out, seen;  // the flagged points' own cells
        for (std::size_t i = 0; i < around.size(); ++i) {
            if (!around[i] || !has_ray(i)) continue;
            const VoxelKey c = voxel_key(rays_[i].dir, inv_cell_);
            if (!seen.insert(packed_key21(c)).second) continue;
            for (int dx = -reach; dx <= reach; ++dx)
                for (int dy = -reach; dy <= reach; ++dy)
                    for (int dz = -reach; dz <= reach; ++dz)
                        out.insert(packed_key21(c + VoxelKey{dx, dy, dz}));
        }
        return out;
    }

    std::vector<Ray> rays_;
    std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed_;
    VeilConfig config_;
    float inv_cell_ = 0, cos_neighbour_ = 0, cos_min_ = 0;
};

}  // namespace

std::vector<std::uint8_t> veiled_points(std::span<const Eigen::Vector3f> points,
                                        std::span<const std::uint8_t> test,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads) {
    std::vector<std::uint8_t> out(points.size(), 0);
    if (std::none_of(test.begin(), test.end(), [](std::uint8_t t) { return t != 0; })) return out;
    const RayGrid grid(points, sensor, config, test, 1);
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        std::vector<std::pair<float, std::uint32_t>> near;
        for (std::size_t i = begin; i < end; ++i)
            if (test[i] && grid.has_ray(i)) out[i] = grid.judge(i, near);
    });
    return out;
}

std::vector<std::uint8_t> grown_veil(std::span<const Eigen::Vector3f> points,
                                     std::span<const std::uint8_t> veiled,
                                     int neighbours,
                                     int threads) {
    std::vector<std::uint8_t> out(veiled.begin(), veiled.end());
    if (std::none_of(veiled.begin(), veiled.end(), [](std::uint8_t t) { return t != 0; }))
        return out;
    const KdTree tree(points, 16, threads);
    const auto k = static_cast<std::size_t>(neighbours) + 1;  // the point itself is among them
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        std::vector<Neighbor> near;
        for (std::size_t i = begin; i < end; ++i) {
            if (veiled[i] || !is_finite(points[i])) continue;
            tree.knn(points[i], k, near);
            int in_veil = 0, counted = 0;
            for (const Neighbor& n : near) {
                const auto j = static_cast<std::size_t>(n.index);
                if (n.index < 0 || j == i || counted == neighbours) continue;
                ++counted;
                in_veil += veiled[j] != 0;
            }
            out[i] = 2 * in_veil > counted;
        }
    });
    return out;
}

std::vector<std::int64_t> veil_surfaces(std::span<const Eigen::Vector3f> points,
                                        std::span<const std::uint8_t> veiled,
                                        const Eigen::Vector3f& sensor,
                                        const VeilConfig& config,
                                        int threads) {
    std::vector<std::int64_t> out(points.size(), -1);
    if (std::none_of(veiled.begin(), veiled.end(), [](std::uint8_t t) { return t != 0; }))
        return out;
    // A veiled point's partners are among the 27 cells around it, and they are judged too.
    const RayGrid grid(points, sensor, config, veiled, 2);
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        std::vector<std::pair<float, std::uint32_t>> near;
        std::vector<std::uint32_t> partners;
        for (std::size_t i = begin; i < end; ++i) {
            if (!veiled[i] || !grid.has_ray(i)) continue;
            grid.judge(i, near, &partners);
            float gap = std::numeric_limits<float>::infinity();
            for (std::uint32_t j : partners) {
                const float g = std::abs(grid.range(j) - grid.range(i));
                // Ties by index, so that the answer does not depend on the neighbours' order.
                const bool nearer = g < gap || (g == gap && static_cast<std::int64_t>(j) < out[i]);
                if (nearer && !grid.judge(j, near)) gap = g, out[i] = j;
            }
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

std::vector<std::uint8_t> near_sensor(std::span<const Eigen::Vector3f> points,
                                      const Eigen::Vector3f& sensor,
                                      double range_m) {
    const double r = std::max(range_m, kAtSensor_m);
    const auto r2 = static_cast<float>(r * r);
    std::vector<std::uint8_t> out(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        out[i] = (points[i] - sensor).squaredNorm() < r2;
    return out;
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
