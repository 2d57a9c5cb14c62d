#include "mapdiff/core/view.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "mapdiff/core/voxel.hpp"

namespace mapdiff {

namespace {

bool less_key(const std::pair<std::uint64_t, Eigen::Vector3f>& a, std::uint64_t key) {
    return a.first < key;
}

}  // namespace

SampledDirections::SampledDirections(const Eigen::Vector3f& sensor, double angle_deg)
    : sensor_(sensor), angle_deg_(angle_deg) {
    const double angle = angle_deg * std::numbers::pi / 180.0;
    // A chord of the unit sphere is shorter than its angle: with cells of the angle's size,
    // every ray within it lies in the 27 cells around a direction.
    inv_cell_ = static_cast<float>(1.0 / angle);
    cos_angle_ = static_cast<float>(std::cos(angle));
}

void SampledDirections::add(const Eigen::Vector3f& unit) {
    keyed_.emplace_back(packed_key21(voxel_key(unit, inv_cell_)), unit);
}

// Stable: rays of one cell keep their order, so directions() read back sort the same.
void SampledDirections::sort_keys() {
    std::stable_sort(keyed_.begin(), keyed_.end(),
                     [](const auto& a, const auto& b) { return a.first < b.first; });
}

SampledDirections::SampledDirections(std::span<const Eigen::Vector3f> points,
                                     const Eigen::Vector3f& sensor,
                                     double angle_deg)
    : SampledDirections(sensor, angle_deg) {
    keyed_.reserve(points.size());
    for (const Eigen::Vector3f& p : points) {
        if (!p.allFinite()) continue;
        const Eigen::Vector3f d = p - sensor;
        const float r = d.norm();
        if (!(r > 0)) continue;
        add(d / r);
    }
    sort_keys();
}

SampledDirections SampledDirections::from_directions(std::span<const Eigen::Vector3f> units,
                                                     const Eigen::Vector3f& sensor,
                                                     double angle_deg) {
    SampledDirections out(sensor, angle_deg);
    out.keyed_.reserve(units.size());
    for (const Eigen::Vector3f& u : units) out.add(u);
    out.sort_keys();
    return out;
}

std::vector<Eigen::Vector3f> SampledDirections::directions() const {
    std::vector<Eigen::Vector3f> out;
    out.reserve(keyed_.size());
    for (const auto& k : keyed_) out.push_back(k.second);
    return out;
}

bool SampledDirections::sampled(const Eigen::Vector3f& x) const {
    if (!x.allFinite()) return false;
    const Eigen::Vector3f d = x - sensor_;
    const float r = d.norm();
    if (!(r > 0)) return false;
    const Eigen::Vector3f u = d / r;
    const VoxelKey c = voxel_key(u, inv_cell_);
    for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
            for (int dz = -1; dz <= 1; ++dz) {
                const std::uint64_t key = packed_key21(c + VoxelKey{dx, dy, dz});
                for (auto s = std::lower_bound(keyed_.begin(), keyed_.end(), key, less_key);
                     s != keyed_.end() && s->first == key; ++s)
                    if (u.dot(s->second) >= cos_angle_) return true;
            }
    return false;
}

std::vector<std::uint8_t> unsampled(const SampledDirections& seen,
                                    std::span<const Eigen::Vector3f> points,
                                    std::span<const std::uint8_t> test) {
    std::vector<std::uint8_t> out(points.size(), 0);
    for (std::size_t i = 0; i < points.size(); ++i)
        if ((test.empty() || test[i]) && points[i].allFinite()) out[i] = !seen.sampled(points[i]);
    return out;
}

}  // namespace mapdiff
