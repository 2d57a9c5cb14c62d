#pragma once
// Voxel keys and a voxel hash map with flat storage, templated over what a voxel holds (an
// occupancy count, an NDT cell, ...). Cells live contiguously in insertion order; the hash only
// maps a key to an index, so iteration is a plain loop and no voxel owns a heap allocation.

#include <tsl/hopscotch_map.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <vector>

namespace mapdiff {

struct VoxelKey {
    std::int32_t x = 0, y = 0, z = 0;
    bool operator==(const VoxelKey& o) const { return x == o.x && y == o.y && z == o.z; }
    VoxelKey operator+(const VoxelKey& o) const { return {x + o.x, y + o.y, z + o.z}; }
};

struct VoxelKeyHash {
    // The spatial hash of Teschner et al. 2003 (three large primes), as used by kiss-icp.
    std::size_t operator()(const VoxelKey& k) const {
        return static_cast<std::size_t>(static_cast<std::uint32_t>(k.x) * 73856093u ^
                                        static_cast<std::uint32_t>(k.y) * 19349669u ^
                                        static_cast<std::uint32_t>(k.z) * 83492791u);
    }
};

// floor() for values in int32 range, in three instructions: without SSE4.1 std::floor is a
// library call, and voxel keys are computed for every point.
inline std::int32_t floor_to_int(float v) {
    const auto i = static_cast<std::int32_t>(v);  // rounds toward zero
    return i - static_cast<std::int32_t>(v < static_cast<float>(i));
}

inline VoxelKey voxel_key(const Eigen::Vector3f& p, float inv_voxel_size) {
    return {floor_to_int(p.x() * inv_voxel_size), floor_to_int(p.y() * inv_voxel_size),
            floor_to_int(p.z() * inv_voxel_size)};
}

inline Eigen::Vector3f voxel_center(const VoxelKey& k, float voxel_size) {
    return {(static_cast<float>(k.x) + 0.5f) * voxel_size,
            (static_cast<float>(k.y) + 0.5f) * voxel_size,
            (static_cast<float>(k.z) + 0.5f) * voxel_size};
}

// A key packed into 64 bits, 21 a coordinate: exact for |coordinate| < 2^20, as the keys of the
// grids over unit directions (core/veil.cpp, core/view.cpp) are for any cell of 1e-6 rad or more.
inline std::uint64_t packed_key21(const VoxelKey& k) {
    constexpr std::int32_t kBias = 1 << 20;
    auto part = [](std::int32_t v) { return static_cast<std::uint64_t>(v + kBias) & 0x1fffff; };
    return part(k.x) << 42 | part(k.y) << 21 | part(k.z);
}

// The 27 offsets of a voxel and its face, edge and corner neighbours, the voxel itself first.
inline const std::vector<VoxelKey>& neighbourhood27() {
    static const std::vector<VoxelKey> offsets = [] {
        std::vector<VoxelKey> o{{0, 0, 0}};
        for (int dx = -1; dx <= 1; ++dx)
            for (int dy = -1; dy <= 1; ++dy)
                for (int dz = -1; dz <= 1; ++dz)
                    if (dx || dy || dz) o.push_back({dx, dy, dz});
        return o;
    }();
    return offsets;
}

template <class Cell>
class VoxelMap {
  public:
    explicit VoxelMap(double voxel_size_m) : voxel_size_m_(voxel_size_m) {}

    double voxel_size_m() const { return voxel_size_m_; }
    float inv_voxel_size() const { return static_cast<float>(1.0 / voxel_size_m_); }
    std::size_t size() const { return cells_.size(); }
    bool empty() const { return cells_.empty(); }
    void reserve(std::size_t n) {
        index_.reserve(n);
        keys_.reserve(n);
        cells_.reserve(n);
    }

    VoxelKey key_of(const Eigen::Vector3f& p) const { return voxel_key(p, inv_voxel_size()); }

    // The index of key in keys()/cells(), its cell default-constructed on first use. One hash
    // probe, where operator[] followed by index_of would take two.
    std::uint32_t insert(const VoxelKey& key) {
        auto [it, inserted] = index_.try_emplace(key, static_cast<std::uint32_t>(cells_.size()));
        if (inserted) {
            keys_.push_back(key);
            cells_.emplace_back();
        }
        return it->second;
    }

    // The cell of key, default-constructed on first use.
    Cell& operator[](const VoxelKey& key) { return cells_[insert(key)]; }

    const Cell* find(const VoxelKey& key) const {
        auto it = index_.find(key);
        return it == index_.end() ? nullptr : &cells_[it->second];
    }
    Cell* find(const VoxelKey& key) {
        auto it = index_.find(key);
        return it == index_.end() ? nullptr : &cells_[it->second];
    }
    bool contains(const VoxelKey& key) const { return index_.find(key) != index_.end(); }
    // Index of key in keys()/cells(), or -1.
    std::int64_t index_of(const VoxelKey& key) const {
        auto it = index_.find(key);
        return it == index_.end() ? -1 : static_cast<std::int64_t>(it->second);
    }

    const std::vector<VoxelKey>& keys() const { return keys_; }
    const std::vector<Cell>& cells() const { return cells_; }
    std::vector<Cell>& cells() { return cells_; }

  private:
    double voxel_size_m_;
    tsl::hopscotch_map<VoxelKey, std::uint32_t, VoxelKeyHash> index_;
    std::vector<VoxelKey> keys_;
    std::vector<Cell> cells_;
};

}  // namespace mapdiff
