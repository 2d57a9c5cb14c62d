#include "mapdiff/methods/occupancy_visibility.hpp"

#include <tsl/hopscotch_set.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <bit>
#include <cmath>
#include <optional>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"

namespace mapdiff::occupancy {

namespace {

constexpr int kWords = OccupancyMap::kMaskWords;
// Cells of 4^3 blocks (32 voxels, 2.4 m at 7.5 cm): in a hall or a street most of a beam runs
// through such cells with no occupied voxel, crossed in one step each.
constexpr int kCellBits = OccupancyMap::kBlockBits + 2;

// Which keys of one level (cells, or blocks) hold an occupied voxel, and for the others a box of
// such free keys around them that a beam crosses in one step: in a hall, the air between the
// pillars. A dense array over the box of the busy keys where that box is small enough, else a
// hash (and single-key boxes).
class FreeBoxes {
  public:
    // max_side: boxes at most this many keys a side (bounds the work of growing them).
    FreeBoxes(const std::vector<VoxelKey>& busy, std::int64_t max_side) : max_side_(max_side) {
        if (busy.empty()) return;
        VoxelKey lo = busy.front(), hi = lo;
        for (const VoxelKey& c : busy) {
            lo = {std::min(lo.x, c.x), std::min(lo.y, c.y), std::min(lo.z, c.z)};
            hi = {std::max(hi.x, c.x), std::max(hi.y, c.y), std::max(hi.z, c.z)};
        }
        const std::int64_t nx = std::int64_t{hi.x} - lo.x + 1, ny = std::int64_t{hi.y} - lo.y + 1,
                           nz = std::int64_t{hi.z} - lo.z + 1;
        const auto limit =
            static_cast<std::int64_t>(std::max<std::size_t>(1 << 20, 16 * busy.size()));
        dense_ =
            nx <= limit && ny <= limit && nz <= limit && nx * ny <= limit && nx * ny * nz <= limit;
        if (!dense_) {
            for (const VoxelKey& c : busy) sparse_busy_.insert(c);
            return;
        }
        lo_ = lo;
        n_[0] = nx;
        n_[1] = ny;
        n_[2] = nz;
        busy_.assign(static_cast<std::size_t>(nx * ny * nz), 0);
        for (const VoxelKey& c : busy) busy_[static_cast<std::size_t>(slot(c))] = 1;
        find_boxes();
    }

    // True for a free key, with a box of free keys that holds it (inclusive); false: busy.
    bool free_box(const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) const {
        lo = hi = c;
        if (!dense_) return sparse_busy_.count(c) == 0;
        const std::int64_t s = slot(c);
        if (s < 0) return true;  // outside the box of the busy keys
        const std::uint32_t b = box_of_[static_cast<std::size_t>(s)];
        if (b == kBusy) return false;
        lo = boxes_[b].lo;
        hi = boxes_[b].hi;
        return true;
    }

  private:
    struct Box {
        VoxelKey lo, hi;
    };
    static constexpr std::uint32_t kBusy = 0xFFFFFFFFu;

    std::int64_t slot(const VoxelKey& c) const {
        const std::int64_t x = std::int64_t{c.x} - lo_.x, y = std::int64_t{c.y} - lo_.y,
                           z = std::int64_t{c.z} - lo_.z;
        if (static_cast<std::uint64_t>(x) >= static_cast<std::uint64_t>(n_[0]) ||
            static_cast<std::uint64_t>(y) >= static_cast<std::uint64_t>(n_[1]) ||
            static_cast<std::uint64_t>(z) >= static_cast<std::uint64_t>(n_[2]))
            return -1;
        return (z * n_[1] + y) * n_[0] + x;
    }
    std::size_t index(const std::int64_t p[3]) const {
        return static_cast<std::size_t>((p[2] * n_[1] + p[1]) * n_[0] + p[0]);
    }
    // Every free entry of the dense grid gets a box of free entries that holds it: from each one
    // not yet in a box, a box grown a layer at a time on each of its six sides while the layer
    // is free (within the grid); its entries not yet in a box take it. Which box an entry gets
    // only changes the speed: any free box is crossed exactly.
    void find_boxes() {
        box_of_.assign(busy_.size(), kBusy);
        std::int64_t p[3];
        for (p[2] = 0; p[2] < n_[2]; ++p[2])
            for (p[1] = 0; p[1] < n_[1]; ++p[1])
                for (p[0] = 0; p[0] < n_[0]; ++p[0]) {
                    if (busy_[index(p)] != 0 || box_of_[index(p)] != kBusy) continue;
                    std::int64_t lo[3] = {p[0], p[1], p[2]}, hi[3] = {p[0], p[1], p[2]};
                    grow(lo, hi);
                    const auto b = static_cast<std::uint32_t>(boxes_.size());
                    auto key = [&](const std::int64_t q[3]) {
                        return VoxelKey{static_cast<std::int32_t>(q[0] + lo_.x),
                                        static_cast<std::int32_t>(q[1] + lo_.y),
                                        static_cast<std::int32_t>(q[2] + lo_.z)};
                    };
                    boxes_.push_back({key(lo), key(hi)});
                    std::int64_t q[3];
                    for (q[2] = lo[2]; q[2] <= hi[2]; ++q[2])
                        for (q[1] = lo[1]; q[1] <= hi[1]; ++q[1])
                            for (q[0] = lo[0]; q[0] <= hi[0]; ++q[0])
                                if (box_of_[index(q)] == kBusy) box_of_[index(q)] = b;
                }
    }
    // Grows the free box [lo, hi] (dense-grid coordinates) a layer at a time, side by side.
    void grow(std::int64_t lo[3], std::int64_t hi[3]) const {
        for (bool grew = true; grew;) {
            grew = false;
            for (int axis = 0; axis < 3; ++axis)
                for (const int side : {-1, 1}) {
                    const std::int64_t layer = side < 0 ? lo[axis] - 1 : hi[axis] + 1;
                    if (layer < 0 || layer >= n_[axis] || hi[axis] - lo[axis] + 1 >= max_side_)
                        continue;
                    std::int64_t a[3] = {lo[0], lo[1], lo[2]}, e[3] = {hi[0], hi[1], hi[2]};
                    a[axis] = e[axis] = layer;
                    if (!all_free(a, e)) continue;
                    (side < 0 ? lo : hi)[axis] = layer;
                    grew = true;
                }
        }
    }
    bool all_free(const std::int64_t a[3], const std::int64_t e[3]) const {
        std::int64_t q[3];
        for (q[2] = a[2]; q[2] <= e[2]; ++q[2])
            for (q[1] = a[1]; q[1] <= e[1]; ++q[1])
                for (q[0] = a[0]; q[0] <= e[0]; ++q[0])
                    if (busy_[index(q)] != 0) return false;
        return true;
    }

    std::int64_t max_side_;
    bool dense_ = true;
    VoxelKey lo_{0, 0, 0};
    std::int64_t n_[3] = {0, 0, 0};
    std::vector<std::uint8_t> busy_;
    std::vector<std::uint32_t> box_of_;  // per dense entry: its free box, or kBusy
    std::vector<Box> boxes_;
    tsl::hopscotch_set<VoxelKey, VoxelKeyHash> sparse_busy_;
};

// What the walk asks of the map, precomputed once per map (BeamIndex): free boxes of cells of
// kCellBits and
// of blocks, each level's keys busy where they hold an occupied voxel.
class OccupiedCells {
  public:
    explicit OccupiedCells(const OccupancyMap& map)
        : cells_(busy_keys(map, kCellBits - OccupancyMap::kBlockBits), kMaxBoxCells),
          blocks_(busy_keys(map, 0), kMaxBoxBlocks) {}

    bool free_cell(const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) const {
        return cells_.free_box(c, lo, hi);
    }
    bool free_block(const VoxelKey& b, VoxelKey& lo, VoxelKey& hi) const {
        return blocks_.free_box(b, lo, hi);
    }

  private:
    static constexpr std::int64_t kMaxBoxCells = 64, kMaxBoxBlocks = 16;

    // The keys (block keys >> shift) of the blocks that hold an occupied voxel, deduplicated.
    static std::vector<VoxelKey> busy_keys(const OccupancyMap& map, int shift) {
        std::vector<VoxelKey> keys;
        tsl::hopscotch_set<VoxelKey, VoxelKeyHash> seen;
        for (std::size_t b = 0; b < map.blocks().size(); ++b) {
            if (!map.blocks()[b].any_occupied()) continue;
            const VoxelKey& k = map.block_keys()[b];
            const VoxelKey c{k.x >> shift, k.y >> shift, k.z >> shift};
            if (shift == 0 || seen.insert(c).second) keys.push_back(c);
        }
        return keys;
    }

    FreeBoxes cells_, blocks_;
};

}  // namespace

struct BeamIndex::Impl {
    using Mask = std::array<std::uint64_t, kWords>;
    // Bit i of a block's mask (i a local index), as OccupancyMap::Block::is_occupied reads it.
    static bool has(const Mask& m, int i) {
        return (m[static_cast<std::size_t>(i >> 6)] >> (i & 63)) & 1u;
    }
    explicit Impl(const OccupancyMap& map) : cells(map) {
        const auto& blocks = map.blocks();
        busy_rank.assign(blocks.size(), -1);
        observed.resize(blocks.size());
        for (std::size_t b = 0; b < blocks.size(); ++b) {
            Mask seen{};
            for (int i = 0; i < OccupancyMap::kBlockVoxels; ++i)
                if (!std::isnan(blocks[b].log_odds[static_cast<std::size_t>(i)]))
                    seen[static_cast<std::size_t>(i >> 6)] |= std::uint64_t{1} << (i & 63);
            observed[b] = seen;
            if (!blocks[b].any_occupied()) continue;
            busy_rank[b] = static_cast<std::int32_t>(busy_block.size());
            busy_block.push_back(static_cast<std::uint32_t>(b));
            occupied.push_back(blocks[b].occupied);
            std::array<std::uint32_t, kWords> first{};
            for (int w = 0; w < kWords; ++w) {
                first[static_cast<std::size_t>(w)] = count;
                count += static_cast<std::uint32_t>(
                    std::popcount(blocks[b].occupied[static_cast<std::size_t>(w)]));
            }
            first_number.push_back(first);
        }
    }
    // The rank among the busy blocks of the block holding key k, or -1.
    std::int64_t rank_of(const OccupancyMap& map, const VoxelKey& k) const {
        const std::int64_t b = map.block_index(OccupancyMap::block_of(k));
        return b < 0 ? -1 : busy_rank[static_cast<std::size_t>(b)];
    }

    OccupiedCells cells;
    std::vector<std::int32_t> busy_rank;    // per map block: its rank among the busy ones, or -1
    std::vector<std::uint32_t> busy_block;  // per rank: the map block (map order)
    std::vector<Mask> occupied;             // per rank: the block's occupied mask
    // Per rank and mask word: occupied voxels before the word's (map order).
    std::vector<std::array<std::uint32_t, kWords>> first_number;
    std::vector<Mask> observed;  // per map block: voxels with a log-odds
    std::uint32_t count = 0;     // occupied voxels
};

BeamIndex::BeamIndex(const OccupancyMap& map) : impl_(std::make_shared<const Impl>(map)) {}

std::int64_t BeamIndex::occupied_number(const OccupancyMap& map, const VoxelKey& k) const {
    const Impl& x = *impl_;
    const std::int64_t r = x.rank_of(map, k);
    if (r < 0) return -1;
    const int i = OccupancyMap::local_index(k);
    const Impl::Mask& m = x.occupied[static_cast<std::size_t>(r)];
    const auto w = static_cast<std::size_t>(i >> 6);
    const std::uint64_t bit = std::uint64_t{1} << (i & 63);
    if (!(m[w] & bit)) return -1;
    return std::int64_t{x.first_number[static_cast<std::size_t>(r)][w]} +
           std::popcount(m[w] & (bit - 1));
}

bool BeamIndex::observed(const OccupancyMap& map, const VoxelKey& k) const {
    const std::int64_t b = map.block_index(OccupancyMap::block_of(k));
    if (b < 0) return false;
    return Impl::has(impl_->observed[static_cast<std::size_t>(b)], OccupancyMap::local_index(k));
}

namespace {

// Marks, per busy block (by rank) and in its occupied-mask layout, the occupied voxels the beam
// from `sensor` to `stop` passes through. Cells and blocks without occupied voxels (most of the
// way: free space) and unobserved ones are crossed without visiting their voxels; the voxels
// visited are those of the plain walk (voxel_traversal.hpp).
std::uint32_t mark_beam(const OccupancyMap& map,
                        const BeamIndex::Impl& x,
                        const Eigen::Vector3f& sensor,
                        const Eigen::Vector3f& stop,
                        std::vector<std::uint64_t>& crossed) {
    const BeamIndex::Impl::Mask* mask = nullptr;
    std::uint64_t* marks = nullptr;
    return traverse_segment_boxes<OccupancyMap::kBlockBits, kCellBits>(
        sensor, stop, map.inv_resolution(),
        [&](const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) { return x.cells.free_cell(c, lo, hi); },
        [&](const VoxelKey& b, VoxelKey& lo, VoxelKey& hi) {
            if (x.cells.free_block(b, lo, hi)) return true;
            // Busy: it exists and holds an occupied voxel.
            const auto rank =
                static_cast<std::size_t>(x.busy_rank[static_cast<std::size_t>(map.block_index(b))]);
            mask = &x.occupied[rank];
            marks = &crossed[rank * kWords];
            return false;
        },
        [&](const VoxelKey& k) {
            const int i = OccupancyMap::local_index(k);
            if (BeamIndex::Impl::has(*mask, i)) {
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
                                           const BeamIndex::Impl& x,
                                           const VoxelMap<std::uint8_t>& occupied,
                                           const std::vector<std::uint64_t>& crossed) {
    std::vector<std::uint8_t> out(occupied.size(), 0);
    auto hit = [&](std::size_t rank, int i) {
        return (crossed[rank * kWords + static_cast<std::size_t>(i >> 6)] >> (i & 63)) & 1u;
    };
    if (x.count == out.size()) {  // occupied_keys() order: busy blocks in map order, bits up
        std::size_t n = 0;
        for (std::size_t r = 0; r < x.occupied.size(); ++r)
            for (int w = 0; w < kWords; ++w)
                for (std::uint64_t bits = x.occupied[r][static_cast<std::size_t>(w)]; bits != 0;
                     bits &= bits - 1)
                    out[n++] = static_cast<std::uint8_t>(hit(r, w * 64 + std::countr_zero(bits)));
        return out;
    }
    for (std::size_t r = 0; r < x.busy_block.size(); ++r)
        map.for_each_occupied(x.busy_block[r], [&](int i, const VoxelKey& k) {
            if (!hit(r, i)) return;
            const std::int64_t index = occupied.index_of(k);
            if (index >= 0) out[static_cast<std::size_t>(index)] = 1;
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
                           int threads,
                           const BeamIndex* index) {
    std::optional<BeamIndex> own;
    if (!index) index = &own.emplace(map);
    const BeamIndex::Impl& x = index->impl();
    Visibility v;
    v.point_observed.assign(points.size(), 0);
    std::vector<std::uint64_t> crossed(x.occupied.size() * kWords, 0);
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
                steps += mark_beam(map, x, sensor, stop, crossed);
                // The walk's last voxel is the point's own (the same float key).
                v.point_observed[i] = !cut && index->observed(map, map.key_of(stop));
            }
            walked.fetch_add(steps, std::memory_order_relaxed);
        },
        256);
    v.voxel_crossed = crossed_in_order(map, x, occupied, crossed);
    v.voxels_walked = walked.load();
    return v;
}

}  // namespace mapdiff::occupancy
