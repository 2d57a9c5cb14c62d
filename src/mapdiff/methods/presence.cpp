#include "mapdiff/methods/presence.hpp"

#include <limits>

#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

void note_presence(Presence& memory,
                   ChangeResult& result,
                   std::span<const Eigen::Vector3f> points,
                   double voxel_m) {
    const std::vector<Eigen::Vector3f>& centres = result.reference_points.vector();
    const std::size_t n = centres.size();
    if (n == 0 || !(voxel_m > 0)) return;
    if (memory.seen.empty()) {
        // Entries that are not centres of voxel_m voxels (an OctoMap file of another resolution)
        // cannot be found from points: the memory stays empty and every share 0.
        const VoxelKey k = voxel_key(centres.front(), static_cast<float>(1.0 / voxel_m));
        if ((voxel_center(k, static_cast<float>(voxel_m)) - centres.front()).norm() >
            0.01 * voxel_m)
            return;
        memory.seen.assign(n, 0);
        memory.entry = VoxelMap<std::uint32_t>(voxel_m);
        memory.entry.reserve(n);
        for (std::size_t v = 0; v < n; ++v)
            memory.entry[memory.entry.key_of(centres[v])] = static_cast<std::uint32_t>(v);
    }
    if (memory.seen.size() != n) return;
    for (Cluster& c : result.clusters) {
        if (c.appeared || c.members.empty()) continue;
        std::size_t in_place = 0;
        for (std::uint32_t m : c.members) in_place += m < n && memory.seen[m] > 0;
        c.seen_in_place = static_cast<float>(double(in_place) / double(c.members.size()));
    }
    // Each voxel once per scan, however many of its points lie in it.
    std::vector<std::uint8_t> hit(n, 0);
    for (const Eigen::Vector3f& p : points)
        if (is_finite(p))
            if (const std::uint32_t* v = memory.entry.find(memory.entry.key_of(p))) hit[*v] = 1;
    constexpr auto kMax = std::numeric_limits<std::uint16_t>::max();
    for (std::size_t v = 0; v < n; ++v)
        if (hit[v] && memory.seen[v] < kMax) ++memory.seen[v];
}

}  // namespace mapdiff
