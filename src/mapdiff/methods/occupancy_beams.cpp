#include "mapdiff/methods/occupancy_beams.hpp"

#include <atomic>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"

namespace mapdiff::occupancy {

BeamCounts zero_counts(std::size_t occupied_voxels) {
    return {std::vector<std::uint32_t>(occupied_voxels, 0),
            std::vector<std::uint32_t>(occupied_voxels, 0)};
}

void count_beams(const OccupancyMap& map,
                 const VoxelMap<std::uint8_t>& occupied,
                 std::span<const Eigen::Vector3f> points,
                 const Eigen::Vector3f& sensor,
                 double max_range_m,
                 int threads,
                 BeamCounts& counts) {
    constexpr int kBits = OccupancyMap::kBlockBits;
    const auto max_range = static_cast<float>(max_range_m);
    const float inv = map.inv_resolution();
    auto bump = [](std::uint32_t& c) {
        std::atomic_ref<std::uint32_t>(c).fetch_add(1, std::memory_order_relaxed);
    };
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
            if (!is_finite(points[i])) continue;
            const Eigen::Vector3f d = points[i] - sensor;
            const float r = d.norm();
            const bool cut = max_range > 0 && r > max_range;
            const Eigen::Vector3f stop =
                cut ? Eigen::Vector3f(sensor + d * (max_range / r)) : points[i];
            const VoxelKey end_key = voxel_key(stop, inv);
            auto need = [&](const VoxelKey& block) {
                const OccupancyMap::Block* b = map.find_block(block);
                return b != nullptr && b->any_occupied();
            };
            traverse_segment_blocks<kBits>(sensor, stop, inv, need, [&](const VoxelKey& k) {
                const bool is_end = k == end_key;
                if (is_end && cut) return false;  // as insert_scan: a cut beam ends nowhere
                if (map.occupied(k)) {
                    const std::int64_t v = occupied.index_of(k);
                    if (v >= 0)
                        bump((is_end ? counts.ended : counts.passed)[static_cast<std::size_t>(v)]);
                }
                return !is_end;
            });
        }
    });
}

std::vector<std::uint8_t> see_through(const BeamCounts& counts, double min_hit_fraction) {
    std::vector<std::uint8_t> out(counts.ended.size(), 0);
    for (std::size_t v = 0; v < out.size(); ++v) {
        const double reached = double(counts.ended[v]) + double(counts.passed[v]);
        out[v] = reached > 0 && double(counts.ended[v]) < min_hit_fraction * reached;
    }
    return out;
}

}  // namespace mapdiff::occupancy
