#pragma once
// The occupancy method's reference map: an occupancy grid at one resolution (7.5 cm by default,
// as the paper's maps) holding OctoMap-style log-odds for every voxel the reference observed,
// occupied or free. Unobserved voxels hold nothing.
//
// Storage: blocks of 8 x 8 x 8 voxels, each one flat array of log-odds (NaN: unobserved) and a
// bit mask of its occupied voxels, found through a dense array of block numbers over the box the
// blocks fill (BlockGrid, index arithmetic; a hash map only for blocks outside it, where a map is
// too sparse for its box). A ray walks through about eight voxels per block, so a traversal does
// one lookup per block, not per voxel, skips blocks without occupied voxels by their mask, and
// free space costs 4 bytes per voxel with no per-voxel allocation. Where an OctoMap file pruned
// eight equal children into one larger leaf, the leaf is expanded to finest voxels (see
// from_leaves): the detector asks "is this voxel observed, is it occupied" at one resolution, and a
// fixed grid answers in O(1).
//
// Updates follow OctoMap (Hornung et al. 2013): log-odds L += log(p / (1 - p)) with p = prob_hit
// (0.7) for the voxel a beam ends in and prob_miss (0.4) for the voxels it crosses, clamped to
// [logit(0.1192), logit(0.971)]; within one scan each voxel is updated once, a hit winning over a
// miss (OctoMap's insertPointCloud). Occupied means L > logit(occupancy_threshold = 0.5).

#include <tsl/hopscotch_map.h>

#include <Eigen/Core>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff::occupancy {

struct LogOddsConfig {
    double prob_hit = 0.7;
    double prob_miss = 0.4;
    double clamping_min = 0.1192;
    double clamping_max = 0.971;
    double occupancy_threshold = 0.5;
};

inline float logit(double p) {
    return static_cast<float>(std::log(p / (1.0 - p)));
}

class OccupancyMap {
  public:
    static constexpr int kBlockBits = 3;
    static constexpr int kBlockSide = 1 << kBlockBits;
    static constexpr int kBlockVoxels = kBlockSide * kBlockSide * kBlockSide;
    static constexpr int kMaskWords = kBlockVoxels / 64;
    struct Block {
        std::array<std::uint64_t, kMaskWords> occupied{};  // bit i: log_odds[i] is occupied
        std::array<float, kBlockVoxels> log_odds;

        bool any_occupied() const {
            std::uint64_t any = 0;
            for (std::uint64_t w : occupied) any |= w;
            return any != 0;
        }
        bool is_occupied(int i) const { return (occupied[i >> 6] >> (i & 63)) & 1u; }
    };

    explicit OccupancyMap(double resolution_m = 0.075, const LogOddsConfig& log_odds = {});

    double resolution_m() const { return resolution_m_; }
    float inv_resolution() const { return inv_resolution_; }
    const LogOddsConfig& log_odds_config() const { return config_; }
    float occupied_log_odds() const { return threshold_; }
    std::size_t block_count() const { return blocks_.size(); }
    std::size_t observed_count() const;  // voxels with a value
    std::size_t occupied_count() const;

    VoxelKey key_of(const Eigen::Vector3f& p) const { return voxel_key(p, inv_resolution_); }
    Eigen::Vector3f centre(const VoxelKey& k) const {
        return voxel_center(k, static_cast<float>(resolution_m_));
    }

    static VoxelKey block_of(const VoxelKey& k) {
        return {k.x >> kBlockBits, k.y >> kBlockBits, k.z >> kBlockBits};
    }
    static int local_index(const VoxelKey& k) {
        constexpr int m = kBlockSide - 1;
        return (k.x & m) | ((k.y & m) << kBlockBits) | ((k.z & m) << (2 * kBlockBits));
    }

    // NaN where unobserved.
    float log_odds(const VoxelKey& k) const {
        const Block* b = find_block(block_of(k));
        return b ? b->log_odds[local_index(k)] : std::numeric_limits<float>::quiet_NaN();
    }
    bool observed(const VoxelKey& k) const { return !std::isnan(log_odds(k)); }
    bool occupied(const VoxelKey& k) const { return log_odds(k) > threshold_; }  // NaN: false

    // The number of the block (its place in blocks()), or -1.
    std::int64_t block_index(const VoxelKey& block_key) const {
        const std::int64_t slot = grid_.slot(block_key);
        if (slot >= 0) return static_cast<std::int64_t>(grid_.blocks[slot]) - 1;
        auto it = index_.find(block_key);
        return it == index_.end() ? -1 : static_cast<std::int64_t>(it->second);
    }
    const Block* find_block(const VoxelKey& block_key) const {
        const std::int64_t b = block_index(block_key);
        return b < 0 ? nullptr : &blocks_[static_cast<std::size_t>(b)];
    }
    void set(const VoxelKey& k, float log_odds) {
        write(block(block_of(k)), local_index(k), log_odds);
    }

    // One scan (points and its sensor origin, same frame as the map): each beam marks the voxels
    // it crosses free and its end voxel occupied, OctoMap's insertPointCloud semantics (above).
    // Beams longer than max_range_m (> 0) are cut there and mark no end voxel. Non-finite points
    // are skipped. Parallel over beams on `threads`; the result does not depend on the count.
    void insert_scan(std::span<const Eigen::Vector3f> points,
                     const Eigen::Vector3f& sensor,
                     double max_range_m,
                     int threads);

    // Occupied voxels, in a fixed order (blocks in creation order, voxels by index in a block).
    std::vector<VoxelKey> occupied_keys() const;
    // visit(local index, key) for block b's occupied voxels, in occupied_keys() order.
    template <class Visit>
    void for_each_occupied(std::size_t b, Visit&& visit) const {
        const VoxelKey base{block_keys_[b].x << kBlockBits, block_keys_[b].y << kBlockBits,
                            block_keys_[b].z << kBlockBits};
        for (int w = 0; w < kMaskWords; ++w)
            for (std::uint64_t bits = blocks_[b].occupied[w]; bits != 0; bits &= bits - 1) {
                const int i = w * 64 + std::countr_zero(bits);
                visit(i, VoxelKey{base.x + (i & (kBlockSide - 1)),
                                  base.y + ((i >> kBlockBits) & (kBlockSide - 1)),
                                  base.z + (i >> (2 * kBlockBits))});
            }
    }

    // The blocks, for whole-map passes (creation order). Writes go through set() and
    // insert_scan(), which keep each block's occupied mask.
    const std::vector<VoxelKey>& block_keys() const { return block_keys_; }
    const std::vector<Block>& blocks() const { return blocks_; }

  private:
    // Block numbers + 1 (0: none) in a dense array over a box of block keys: every block inside
    // the box is in it; blocks outside are found through the hash.
    struct BlockGrid {
        VoxelKey lo;
        std::int64_t nx = 0, ny = 0, nz = 0;
        std::vector<std::uint32_t> blocks;
        std::int64_t slot(const VoxelKey& b) const {
            const std::int64_t x = std::int64_t{b.x} - lo.x, y = std::int64_t{b.y} - lo.y,
                               z = std::int64_t{b.z} - lo.z;
            if (static_cast<std::uint64_t>(x) >= static_cast<std::uint64_t>(nx) ||
                static_cast<std::uint64_t>(y) >= static_cast<std::uint64_t>(ny) ||
                static_cast<std::uint64_t>(z) >= static_cast<std::uint64_t>(nz))
                return -1;
            return (z * ny + y) * nx + x;
        }
    };

    Block& block(const VoxelKey& block_key);  // created unobserved on first use
    void write(Block& b, int i, float log_odds) {
        b.log_odds[i] = log_odds;
        const std::uint64_t bit = std::uint64_t{1} << (i & 63);
        if (log_odds > threshold_)  // NaN: not occupied
            b.occupied[i >> 6] |= bit;
        else
            b.occupied[i >> 6] &= ~bit;
    }
    void regrow_grid();

    double resolution_m_;
    float inv_resolution_;
    LogOddsConfig config_;
    float hit_, miss_, min_, max_, threshold_;
    tsl::hopscotch_map<VoxelKey, std::uint32_t, VoxelKeyHash> index_;
    std::vector<VoxelKey> block_keys_;
    std::vector<Block> blocks_;
    BlockGrid grid_;
    VoxelKey box_lo_{INT32_MAX, INT32_MAX, INT32_MAX}, box_hi_{INT32_MIN, INT32_MIN, INT32_MIN};
    std::size_t outside_grid_ = 0;  // blocks created outside the grid since it was last built
};

// A map from OctoMap leaves as io::read_octomap gives them (every leaf, occupied and free, at its
// centre, with fields log_odds and leaf_size, metadata octomap.*): pruned leaves are expanded to
// the finest resolution. More than `max_voxels` finest voxels is an error (a malformed file).
Expected<OccupancyMap> map_from_octomap_cloud(const PointCloud& leaves,
                                              std::size_t max_voxels = std::size_t{1} << 31);

// True when the cloud came from an OctoMap file (it has metadata octomap.resolution).
bool is_octomap_cloud(const PointCloud& cloud);

}  // namespace mapdiff::occupancy
