#include "mapdiff/core/voxel_counts.hpp"

#include <algorithm>
#include <limits>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff {

namespace {

// Each point's key (computed in parallel: it is the per-point arithmetic), and their box.
std::vector<VoxelKey> point_keys(std::span<const Eigen::Vector3f> points,
                                 float inv_voxel_size,
                                 int threads,
                                 VoxelKey& lo,
                                 VoxelKey& hi,
                                 std::vector<std::uint8_t>& finite) {
    std::vector<VoxelKey> keys(points.size());
    finite.assign(points.size(), 0);
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i)
            if (points[i].allFinite()) {
                keys[i] = voxel_key(points[i], inv_voxel_size);
                finite[i] = 1;
            }
    });
    constexpr std::int32_t kMax = std::numeric_limits<std::int32_t>::max();
    lo = {kMax, kMax, kMax};
    hi = {-kMax, -kMax, -kMax};
    for (std::size_t i = 0; i < keys.size(); ++i)
        if (finite[i]) {
            lo = {std::min(lo.x, keys[i].x), std::min(lo.y, keys[i].y), std::min(lo.z, keys[i].z)};
            hi = {std::max(hi.x, keys[i].x), std::max(hi.y, keys[i].y), std::max(hi.z, keys[i].z)};
        }
    return keys;
}

}  // namespace

VoxelCounts VoxelCounts::of(std::span<const Eigen::Vector3f> points,
                            double voxel_size_m,
                            int threads,
                            std::size_t max_dense_voxels) {
    VoxelCounts c;
    c.voxel_size_m_ = voxel_size_m;
    c.point_voxel_.assign(points.size(), -1);
    VoxelKey lo, hi;
    std::vector<std::uint8_t> finite;
    const std::vector<VoxelKey> keys =
        point_keys(points, static_cast<float>(1.0 / voxel_size_m), threads, lo, hi, finite);
    const bool any = lo.x <= hi.x;
    const double volume =
        any ? (double(hi.x) - lo.x + 1) * (double(hi.y) - lo.y + 1) * (double(hi.z) - lo.z + 1)
            : 0.0;
    c.dense_ = any && volume <= static_cast<double>(max_dense_voxels);
    // Numbers a new voxel on first sight.
    auto number = [&](std::int32_t& slot, const VoxelKey& key) {
        if (slot < 0) {
            slot = static_cast<std::int32_t>(c.keys_.size());
            c.keys_.push_back(key);
            c.counts_.push_back(0);
        }
        ++c.counts_[static_cast<std::size_t>(slot)];
        return slot;
    };
    if (c.dense_) {
        c.lo_ = lo;
        c.dims_ = {hi.x - lo.x + 1, hi.y - lo.y + 1, hi.z - lo.z + 1};
        c.slot_.assign(static_cast<std::size_t>(volume), -1);
        for (std::size_t i = 0; i < keys.size(); ++i) {
            if (!finite[i]) continue;
            const VoxelKey& k = keys[i];
            const std::size_t at =
                (static_cast<std::size_t>(k.z - lo.z) * c.dims_.y() + (k.y - lo.y)) * c.dims_.x() +
                (k.x - lo.x);
            c.point_voxel_[i] = number(c.slot_[at], k);
        }
    } else {
        // The map numbers cells in insertion order, which is already first-point order.
        c.sparse_ = VoxelMap<std::uint8_t>(voxel_size_m);
        for (std::size_t i = 0; i < keys.size(); ++i) {
            if (!finite[i]) continue;
            const std::uint32_t cell = c.sparse_.insert(keys[i]);
            if (cell == c.keys_.size()) {
                c.keys_.push_back(keys[i]);
                c.counts_.push_back(0);
            }
            ++c.counts_[cell];
            c.point_voxel_[i] = static_cast<std::int32_t>(cell);
        }
    }
    return c;
}

std::uint32_t VoxelCounts::count(const VoxelKey& key) const {
    const std::int64_t v = index_of(key);
    return v < 0 ? 0 : counts_[static_cast<std::size_t>(v)];
}

std::int64_t VoxelCounts::index_of(const VoxelKey& key) const {
    if (dense_) {
        const std::int64_t x = std::int64_t{key.x} - lo_.x, y = std::int64_t{key.y} - lo_.y,
                           z = std::int64_t{key.z} - lo_.z;
        if (x < 0 || y < 0 || z < 0 || x >= dims_.x() || y >= dims_.y() || z >= dims_.z())
            return -1;
        return slot_[static_cast<std::size_t>((z * dims_.y() + y) * dims_.x() + x)];
    }
    return sparse_.index_of(key);
}

}  // namespace mapdiff
