#include "mapdiff/methods/occupancy_visibility.hpp"

#include <atomic>
#include <bit>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"

namespace mapdiff::occupancy {

namespace {

constexpr int kWords = OccupancyMap::kMaskWords;

// Marks, per block and in its occupied-mask layout, the occupied voxels the beam from `sensor` to
// `stop` passes through. Blocks without occupied voxels (most of the way: free space) and
// unobserved ones are crossed without visiting their voxels; the voxels visited are those of the
// plain walk (voxel_traversal.hpp).
std::uint32_t mark_beam(const OccupancyMap& map,
                        const Eigen::Vector3f& sensor,
                        const Eigen::Vector3f& stop,
                        std::vector<std::uint64_t>& crossed) {
    const OccupancyMap::Block* block = nullptr;
    std::uint64_t* marks = nullptr;
    return traverse_segment_blocks<OccupancyMap::kBlockBits>(
        sensor, stop, map.inv_resolution(),
        [&](const VoxelKey& b) {
            const std::int64_t index = map.block_index(b);
            if (index < 0) return false;
            block = &map.blocks()[static_cast<std::size_t>(index)];
            marks = &crossed[static_cast<std::size_t>(index) * kWords];
            return block->any_occupied();
        },
        [&](const VoxelKey& k) {
            const int i = OccupancyMap::local_index(k);
            if (block->is_occupied(i)) {
                std::atomic_ref<std::uint64_t> word(marks[i >> 6]);
                const std::uint64_t bit = std::uint64_t{1} << (i & 63);
                // Many beams cross the same voxel: a read costs less than an atomic update.
                if (!(word.load(std::memory_order_relaxed) & bit))
                    word.fetch_or(bit, std::memory_order_relaxed);
            }
            return true;
        });
}

// The crossed marks in `occupied`'s numbering: the map's occupied_keys() order, or, should the
// caller number the voxels otherwise, through its hash.
std::vector<std::uint8_t> crossed_in_order(const OccupancyMap& map,
                                           const VoxelMap<std::uint8_t>& occupied,
                                           const std::vector<std::uint64_t>& crossed) {
    std::vector<std::uint8_t> out(occupied.size(), 0);
    const bool same_order = map.occupied_count() == occupied.size();
    std::size_t rank = 0;
    for (std::size_t b = 0; b < map.blocks().size(); ++b)
        map.for_each_occupied(b, [&](int i, const VoxelKey& k) {
            const bool hit =
                (crossed[b * kWords + static_cast<std::size_t>(i >> 6)] >> (i & 63)) & 1u;
            if (same_order) {
                out[rank++] = hit;
            } else if (hit) {
                const std::int64_t index = occupied.index_of(k);
                if (index >= 0) out[static_cast<std::size_t>(index)] = 1;
            }
        });
    return out;
}

}  // namespace

Visibility cast_visibility(const OccupancyMap& map,
                           const VoxelMap<std::uint8_t>& occupied,
                           std::span<const Eigen::Vector3f> points,
                           std::span<const std::uint8_t> use,
                           const Eigen::Vector3f& sensor,
                           double max_range_m,
                           int threads) {
    Visibility v;
    v.point_observed.assign(points.size(), 0);
    std::vector<std::uint64_t> crossed(map.blocks().size() * kWords, 0);
    const auto max_range = static_cast<float>(max_range_m);
    std::atomic<std::uint64_t> walked{0};
    parallel_for_chunks(
        points.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            std::uint64_t steps = 0;
            for (std::size_t i = begin; i < end; ++i) {
                if (!is_finite(points[i]) || (!use.empty() && !use[i])) continue;
                Eigen::Vector3f stop = points[i];
                const Eigen::Vector3f d = stop - sensor;
                const float r = d.norm();
                const bool cut = max_range > 0 && r > max_range;
                if (cut) stop = sensor + d * (max_range / r);
                steps += mark_beam(map, sensor, stop, crossed);
                // The walk's last voxel is the point's own (the same float key).
                v.point_observed[i] = !cut && map.observed(map.key_of(stop));
            }
            walked.fetch_add(steps, std::memory_order_relaxed);
        },
        256);
    v.voxel_crossed = crossed_in_order(map, occupied, crossed);
    v.voxels_walked = walked.load();
    return v;
}

}  // namespace mapdiff::occupancy
