#include "mapdiff/methods/occupancy_map.hpp"

#include <algorithm>
#include <atomic>
#include <charconv>
#include <mutex>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"

namespace mapdiff::occupancy {

namespace {

constexpr std::uint8_t kMiss = 1, kHit = 2;

bool key_less(const VoxelKey& a, const VoxelKey& b) {
    if (a.x != b.x) return a.x < b.x;
    if (a.y != b.y) return a.y < b.y;
    return a.z < b.z;
}

// Where the beam from sensor to p ends, and whether it ends in a return (not cut at max range).
bool beam_end(const Eigen::Vector3f& sensor,
              const Eigen::Vector3f& p,
              float max_range,
              Eigen::Vector3f& end) {
    const Eigen::Vector3f d = p - sensor;
    const float r = d.norm();
    if (max_range > 0 && r > max_range) {
        end = sensor + d * (max_range / r);
        return false;
    }
    end = p;
    return true;
}

}  // namespace

OccupancyMap::OccupancyMap(double resolution_m, const LogOddsConfig& log_odds)
    : resolution_m_(resolution_m),
      inv_resolution_(static_cast<float>(1.0 / resolution_m)),
      config_(log_odds),
      hit_(logit(log_odds.prob_hit)),
      miss_(logit(log_odds.prob_miss)),
      min_(logit(log_odds.clamping_min)),
      max_(logit(log_odds.clamping_max)),
      threshold_(logit(log_odds.occupancy_threshold)) {}

OccupancyMap::Block& OccupancyMap::block(const VoxelKey& block_key) {
    const std::int64_t known = block_index(block_key);
    if (known >= 0) return blocks_[static_cast<std::size_t>(known)];
    const auto number = static_cast<std::uint32_t>(blocks_.size());
    index_.emplace(block_key, number);
    block_keys_.push_back(block_key);
    blocks_.emplace_back();
    blocks_.back().log_odds.fill(std::numeric_limits<float>::quiet_NaN());
    box_lo_ = {std::min(box_lo_.x, block_key.x), std::min(box_lo_.y, block_key.y),
               std::min(box_lo_.z, block_key.z)};
    box_hi_ = {std::max(box_hi_.x, block_key.x), std::max(box_hi_.y, block_key.y),
               std::max(box_hi_.z, block_key.z)};
    const std::int64_t slot = grid_.slot(block_key);
    if (slot >= 0) {
        grid_.blocks[static_cast<std::size_t>(slot)] = number + 1;
    } else if (++outside_grid_ > std::max<std::size_t>(64, blocks_.size() / 4)) {
        regrow_grid();
    }
    return blocks_.back();
}

// The grid over the box of all blocks, when that box holds at most 32 slots per block (4 bytes
// each, against 2 KiB a block): maps as dense as a building or a street. Called after a quarter
// of the blocks were created outside the grid, so rebuilding costs O(1) per block overall.
void OccupancyMap::regrow_grid() {
    outside_grid_ = 0;
    const std::int64_t nx = std::int64_t{box_hi_.x} - box_lo_.x + 1,
                       ny = std::int64_t{box_hi_.y} - box_lo_.y + 1,
                       nz = std::int64_t{box_hi_.z} - box_lo_.z + 1;
    const auto limit =
        static_cast<std::int64_t>(std::max<std::size_t>(1 << 16, 32 * blocks_.size()));
    if (nx > limit || ny > limit || nz > limit || nx * ny > limit || nx * ny * nz > limit) return;
    grid_.lo = box_lo_;
    grid_.nx = nx;
    grid_.ny = ny;
    grid_.nz = nz;
    grid_.blocks.assign(static_cast<std::size_t>(nx * ny * nz), 0);
    for (std::size_t b = 0; b < block_keys_.size(); ++b)
        grid_.blocks[static_cast<std::size_t>(grid_.slot(block_keys_[b]))] =
            static_cast<std::uint32_t>(b + 1);
}

std::size_t OccupancyMap::observed_count() const {
    std::size_t n = 0;
    for (const Block& b : blocks_)
        for (float v : b.log_odds) n += !std::isnan(v);
    return n;
}

std::size_t OccupancyMap::occupied_count() const {
    std::size_t n = 0;
    for (const Block& b : blocks_)
        for (std::uint64_t w : b.occupied) n += static_cast<std::size_t>(std::popcount(w));
    return n;
}

std::vector<VoxelKey> OccupancyMap::occupied_keys() const {
    std::vector<VoxelKey> out;
    out.reserve(occupied_count());
    for (std::size_t b = 0; b < blocks_.size(); ++b)
        for_each_occupied(b, [&](int, const VoxelKey& k) { out.push_back(k); });
    return out;
}

void OccupancyMap::insert_scan(std::span<const Eigen::Vector3f> points,
                               const Eigen::Vector3f& sensor,
                               double max_range_m,
                               int threads) {
    const auto max_range = static_cast<float>(max_range_m);
    const float inv = inv_resolution_;
    // 1. The blocks the beams reach that do not exist yet (read-only on the map, parallel),
    //    created in sorted order so that block numbering does not depend on the threads.
    std::mutex merge;
    std::vector<VoxelKey> missing;
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        std::vector<VoxelKey> local;
        for (std::size_t i = begin; i < end; ++i) {
            if (!is_finite(points[i])) continue;
            Eigen::Vector3f stop;
            beam_end(sensor, points[i], max_range, stop);
            VoxelKey last{INT32_MIN, INT32_MIN, INT32_MIN};
            traverse_segment(sensor, stop, inv, [&](const VoxelKey& k) {
                const VoxelKey b = block_of(k);
                if (!(b == last)) {
                    last = b;
                    if (block_index(b) < 0) local.push_back(b);
                }
                return true;
            });
        }
        std::sort(local.begin(), local.end(), key_less);
        local.erase(std::unique(local.begin(), local.end()), local.end());
        std::lock_guard<std::mutex> lock(merge);
        missing.insert(missing.end(), local.begin(), local.end());
    });
    std::sort(missing.begin(), missing.end(), key_less);
    missing.erase(std::unique(missing.begin(), missing.end()), missing.end());
    index_.reserve(blocks_.size() + missing.size());
    blocks_.reserve(blocks_.size() + missing.size());
    block_keys_.reserve(blocks_.size() + missing.size());
    for (const VoxelKey& b : missing) block(b);

    // 2. Mark what each beam did (parallel; marks only ever gain bits, so order is irrelevant).
    std::vector<std::uint8_t> marks(blocks_.size() * kBlockVoxels, 0);
    std::vector<std::uint8_t> touched(blocks_.size(), 0);
    parallel_for_chunks(points.size(), threads, [&](std::size_t begin, std::size_t end) {
        for (std::size_t i = begin; i < end; ++i) {
            if (!is_finite(points[i])) continue;
            Eigen::Vector3f stop;
            const bool hit = beam_end(sensor, points[i], max_range, stop);
            const VoxelKey end_key = voxel_key(stop, inv);
            VoxelKey last{INT32_MIN, INT32_MIN, INT32_MIN};
            std::uint32_t number = 0;
            traverse_segment(sensor, stop, inv, [&](const VoxelKey& k) {
                const bool is_end = k == end_key;
                if (is_end && !hit) return false;  // OctoMap leaves a cut beam's last voxel out
                const VoxelKey b = block_of(k);
                if (!(b == last)) {
                    last = b;
                    number = static_cast<std::uint32_t>(block_index(b));
                    std::atomic_ref<std::uint8_t>(touched[number])
                        .store(1, std::memory_order_relaxed);
                }
                // Beams near the sensor share voxels: most marks are there already, and a read
                // costs far less than an atomic read-modify-write.
                const std::uint8_t mark = is_end ? kHit : kMiss;
                std::atomic_ref<std::uint8_t> m(
                    marks[std::size_t{number} * kBlockVoxels + local_index(k)]);
                if ((m.load(std::memory_order_relaxed) & mark) != mark)
                    m.fetch_or(mark, std::memory_order_relaxed);
                return !is_end;
            });
        }
    });

    // 3. One update per marked voxel, a hit winning over a miss.
    parallel_for_chunks(
        blocks_.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t b = begin; b < end; ++b) {
                if (!touched[b]) continue;
                const std::uint8_t* m = &marks[b * kBlockVoxels];
                for (int i = 0; i < kBlockVoxels; ++i) {
                    if (!m[i]) continue;
                    const float l = blocks_[b].log_odds[i];
                    const float base = std::isnan(l) ? 0.0f : l;
                    write(blocks_[b], i,
                          std::clamp(base + ((m[i] & kHit) ? hit_ : miss_), min_, max_));
                }
            }
        },
        64);
}

bool is_octomap_cloud(const PointCloud& cloud) {
    return cloud.meta("octomap.resolution") != nullptr;
}

namespace {

double meta_number(const PointCloud& cloud, const char* key, double fallback) {
    const std::string* text = cloud.meta(key);
    if (!text) return fallback;
    double v = fallback;
    const auto [ptr, ec] = std::from_chars(text->data(), text->data() + text->size(), v);
    return ec == std::errc() ? v : fallback;
}

}  // namespace

Expected<OccupancyMap> map_from_octomap_cloud(const PointCloud& leaves, std::size_t max_voxels) {
    const double res = meta_number(leaves, "octomap.resolution", 0.0);
    if (!(res > 0)) return make_error("OctoMap resolution is not > 0");
    LogOddsConfig lo;
    lo.prob_hit = meta_number(leaves, "octomap.prob_hit", lo.prob_hit);
    lo.prob_miss = meta_number(leaves, "octomap.prob_miss", lo.prob_miss);
    lo.clamping_min = meta_number(leaves, "octomap.clamping_min", lo.clamping_min);
    lo.clamping_max = meta_number(leaves, "octomap.clamping_max", lo.clamping_max);
    lo.occupancy_threshold =
        meta_number(leaves, "octomap.occupancy_threshold", lo.occupancy_threshold);
    const Field* log_odds = leaves.field("log_odds");
    const Field* size = leaves.field("leaf_size");
    if (!log_odds || !size || log_odds->type != ScalarType::Float32 ||
        size->type != ScalarType::Float32)
        return make_error("OctoMap cloud lacks the float32 fields log_odds and leaf_size");
    const auto l = log_odds->as<float>();
    const auto s = size->as<float>();
    // Count first, so a malformed file cannot make us allocate without bound.
    std::size_t total = 0;
    std::vector<std::int32_t> side(leaves.size());
    for (std::size_t i = 0; i < leaves.size(); ++i) {
        const double n = std::round(s[i] / res);
        if (!(n >= 1 && n <= 65536) || !is_finite(leaves.points[i]))
            return make_error("OctoMap leaf " + std::to_string(i) + " has an invalid size");
        side[i] = static_cast<std::int32_t>(n);
        total += static_cast<std::size_t>(n * n * n);
        if (total > max_voxels)
            return make_error("OctoMap expands to more than " + std::to_string(max_voxels) +
                              " voxels at its resolution");
    }
    OccupancyMap map(res, lo);
    // Keys are of the cloud's coordinates (relative to its origin), like every map point.
    for (std::size_t i = 0; i < leaves.size(); ++i) {
        // The leaf's lowest corner in voxel units; exact after rounding (centres lie on the
        // grid of half voxels).
        const Eigen::Vector3d corner =
            leaves.points[i].cast<double>() / res - Eigen::Vector3d::Constant(side[i] / 2.0);
        const VoxelKey k0{static_cast<std::int32_t>(std::lround(corner.x())),
                          static_cast<std::int32_t>(std::lround(corner.y())),
                          static_cast<std::int32_t>(std::lround(corner.z()))};
        for (std::int32_t z = 0; z < side[i]; ++z)
            for (std::int32_t y = 0; y < side[i]; ++y)
                for (std::int32_t x = 0; x < side[i]; ++x)
                    map.set({k0.x + x, k0.y + y, k0.z + z}, l[i]);
    }
    return map;
}

}  // namespace mapdiff::occupancy
