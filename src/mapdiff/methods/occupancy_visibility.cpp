#include "mapdiff/methods/occupancy_visibility.hpp"

#include <tsl/hopscotch_set.h>

#include <algorithm>
#include <atomic>
#include <bit>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"

namespace mapdiff::occupancy {

namespace {

constexpr int kWords = OccupancyMap::kMaskWords;
// Cells of 4^3 blocks (32 voxels, 2.4 m at 7.5 cm): in a hall or a street most of a beam runs
// through such cells with no occupied voxel, crossed in one step each.
constexpr int kCellBits = OccupancyMap::kBlockBits + 2;

// What the walk asks of the map, precomputed once per scan: per block whether it holds an
// occupied voxel (a byte array, not the 2 KiB blocks), and per cell of kCellBits the same, in a
// dense array over the box of the occupied blocks where that box is small enough, else a hash.
class OccupiedCells {
  public:
    explicit OccupiedCells(const OccupancyMap& map) {
        const auto& blocks = map.blocks();
        block_any_.resize(blocks.size());
        std::vector<VoxelKey> cells;
        for (std::size_t b = 0; b < blocks.size(); ++b) {
            block_any_[b] = blocks[b].any_occupied();
            if (block_any_[b]) cells.push_back(cell_of_block(map.block_keys()[b]));
        }
        if (cells.empty()) return;
        VoxelKey lo = cells.front(), hi = lo;
        for (const VoxelKey& c : cells) {
            lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
            hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
        }
        const std::int64_t nx = std::int64_t{hi.x} - lo.x + 1, ny = std::int64_t{hi.y} - lo.y + 1,
                           nz = std::int64_t{hi.z} - lo.z + 1;
        const auto limit =
            static_cast<std::int64_t>(std::max<std::size_t>(1 << 20, 16 * cells.size()));
        dense_ =
            nx <= limit && ny <= limit && nz <= limit && nx * ny <= limit && nx * ny * nz <= limit;
        if (dense_) {
            lo_ = lo;
            nx_ = nx;
            ny_ = ny;
            nz_ = nz;
            dense_any_.assign(static_cast<std::size_t>(nx * ny * nz), 0);
            for (const VoxelKey& c : cells) dense_any_[static_cast<std::size_t>(slot(c))] = 1;
        } else {
            for (const VoxelKey& c : cells) sparse_any_.insert(c);
        }
    }

    bool block(std::size_t b) const { return block_any_[b] != 0; }
    bool cell(const VoxelKey& c) const {
        if (!dense_) return sparse_any_.count(c) != 0;
        const std::int64_t s = slot(c);
        return s >= 0 && dense_any_[static_cast<std::size_t>(s)] != 0;
    }

  private:
    static VoxelKey cell_of_block(const VoxelKey& b) {
        constexpr int shift = kCellBits - OccupancyMap::kBlockBits;
        return {b.x >> shift, b.y >> shift, b.z >> shift};
    }
    std::int64_t slot(const VoxelKey& c) const {
        const std::int64_t x = std::int64_t{c.x} - lo_.x, y = std::int64_t{c.y} - lo_.y,
                           z = std::int64_t{c.z} - lo_.z;
        if (static_cast<std::uint64_t>(x) >= static_cast<std::uint64_t>(nx_) ||
            static_cast<std::uint64_t>(y) >= static_cast<std::uint64_t>(ny_) ||
            static_cast<std::uint64_t>(z) >= static_cast<std::uint64_t>(nz_))
            return -1;
        return (z * ny_ + y) * nx_ + x;
    }

    std::vector<std::uint8_t> block_any_;
    bool dense_ = true;
    VoxelKey lo_{0, 0, 0};
    std::int64_t nx_ = 0, ny_ = 0, nz_ = 0;
    std::vector<std::uint8_t> dense_any_;
    tsl::hopscotch_set<VoxelKey, VoxelKeyHash> sparse_any_;
};

// Marks, per block and in its occupied-mask layout, the occupied voxels the beam from `sensor` to
// `stop` passes through. Cells and blocks without occupied voxels (most of the way: free space)
// and unobserved ones are crossed without visiting their voxels; the voxels visited are those of
// the plain walk (voxel_traversal.hpp).
std::uint32_t mark_beam(const OccupancyMap& map,
                        const OccupiedCells& any,
                        const Eigen::Vector3f& sensor,
                        const Eigen::Vector3f& stop,
                        std::vector<std::uint64_t>& crossed) {
    const OccupancyMap::Block* block = nullptr;
    std::uint64_t* marks = nullptr;
    return traverse_segment_two_level<OccupancyMap::kBlockBits, kCellBits>(
        sensor, stop, map.inv_resolution(), [&](const VoxelKey& c) { return any.cell(c); },
        [&](const VoxelKey& b) {
            const std::int64_t index = map.block_index(b);
            if (index < 0 || !any.block(static_cast<std::size_t>(index))) return false;
            block = &map.blocks()[static_cast<std::size_t>(index)];
            marks = &crossed[static_cast<std::size_t>(index) * kWords];
            return true;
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
    const OccupiedCells any(map);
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
                steps += mark_beam(map, any, sensor, stop, crossed);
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
