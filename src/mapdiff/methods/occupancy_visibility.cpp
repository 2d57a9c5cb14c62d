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
            find_free_boxes();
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

    // True for a cell without occupied voxels, with a box of such cells around it (cell keys,
    // inclusive) that a beam can cross in one step: in a hall, the air between the pillars.
    bool free_box(const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) const {
        if (!dense_) {
            lo = hi = c;
            return sparse_any_.count(c) == 0;
        }
        const std::int64_t s = slot(c);
        if (s < 0) {  // outside the box of the occupied cells
            lo = hi = c;
            return true;
        }
        const std::uint32_t b = box_of_[static_cast<std::size_t>(s)];
        if (b == kNoBox) return false;
        lo = boxes_[b].lo;
        hi = boxes_[b].hi;
        return true;
    }

  private:
    struct Box {
        VoxelKey lo, hi;  // cell keys, inclusive
    };
    static constexpr std::uint32_t kNoBox = 0xFFFFFFFFu;
    // Free boxes at most this many cells a side (bounds the work of growing them).
    static constexpr std::int64_t kMaxBoxCells = 64;

    bool free_at(std::int64_t x, std::int64_t y, std::int64_t z) const {
        return dense_any_[static_cast<std::size_t>((z * ny_ + y) * nx_ + x)] == 0;
    }
    // Every free cell of the dense grid gets a box of free cells that holds it: from each cell
    // not yet in one, a box grown a layer at a time on each of its six sides while the layer is
    // free (within the grid); its cells not yet in a box take it. Which box a cell gets only
    // changes the speed (any free box is crossed exactly).
    void find_free_boxes() {
        box_of_.assign(dense_any_.size(), kNoBox);
        for (std::int64_t z = 0; z < nz_; ++z)
            for (std::int64_t y = 0; y < ny_; ++y)
                for (std::int64_t x = 0; x < nx_; ++x) {
                    const auto s = static_cast<std::size_t>((z * ny_ + y) * nx_ + x);
                    if (dense_any_[s] != 0 || box_of_[s] != kNoBox) continue;
                    std::int64_t lo[3] = {x, y, z}, hi[3] = {x, y, z};
                    grow(lo, hi);
                    const auto b = static_cast<std::uint32_t>(boxes_.size());
                    boxes_.push_back({{static_cast<std::int32_t>(lo[0] + lo_.x),
                                       static_cast<std::int32_t>(lo[1] + lo_.y),
                                       static_cast<std::int32_t>(lo[2] + lo_.z)},
                                      {static_cast<std::int32_t>(hi[0] + lo_.x),
                                       static_cast<std::int32_t>(hi[1] + lo_.y),
                                       static_cast<std::int32_t>(hi[2] + lo_.z)}});
                    for (std::int64_t k = lo[2]; k <= hi[2]; ++k)
                        for (std::int64_t j = lo[1]; j <= hi[1]; ++j)
                            for (std::int64_t i = lo[0]; i <= hi[0]; ++i) {
                                auto& owner =
                                    box_of_[static_cast<std::size_t>((k * ny_ + j) * nx_ + i)];
                                if (owner == kNoBox) owner = b;
                            }
                }
    }
    // Grows the free box [lo, hi] (dense-grid coordinates) a layer at a time, side by side.
    void grow(std::int64_t lo[3], std::int64_t hi[3]) const {
        const std::int64_t n[3] = {nx_, ny_, nz_};
        bool grew = true;
        while (grew) {
            grew = false;
            for (int axis = 0; axis < 3; ++axis)
                for (const int side : {-1, 1}) {
                    const std::int64_t layer = side < 0 ? lo[axis] - 1 : hi[axis] + 1;
                    if (layer < 0 || layer >= n[axis] || hi[axis] - lo[axis] + 1 >= kMaxBoxCells)
                        continue;
                    std::int64_t a[3] = {lo[0], lo[1], lo[2]}, e[3] = {hi[0], hi[1], hi[2]};
                    a[axis] = e[axis] = layer;
                    bool free = true;
                    for (std::int64_t k = a[2]; k <= e[2] && free; ++k)
                        for (std::int64_t j = a[1]; j <= e[1] && free; ++j)
                            for (std::int64_t i = a[0]; i <= e[0] && free; ++i)
                                free = free_at(i, j, k);
                    if (!free) continue;
                    (side < 0 ? lo : hi)[axis] = layer;
                    grew = true;
                }
        }
    }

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
    std::vector<std::uint32_t> box_of_;  // per dense cell: its free box, or kNoBox (occupied)
    std::vector<Box> boxes_;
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
    return traverse_segment_boxes<OccupancyMap::kBlockBits, kCellBits>(
        sensor, stop, map.inv_resolution(),
        [&](const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) { return any.free_box(c, lo, hi); },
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
