// occupancy, the fast paths against brute-force oracles: the block-skipping voxel walk against
// the plain Amanatides-Woo walk (the same voxels, float rounding included), the map's dense block
// grid and occupied masks against a std::map of every voxel set, and the ray-casting stage
// against the straightforward implementation it replaced (every beam walked voxel by voxel,
// occupied voxels numbered through the hash) on random maps and a simulated scene.

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <numbers>
#include <numeric>
#include <random>
#include <span>
#include <tuple>
#include <utility>
#include <vector>

#include "mapdiff/core/kdtree.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_cull.hpp"
#include "mapdiff/methods/occupancy_distance.hpp"
#include "mapdiff/methods/occupancy_map.hpp"
#include "mapdiff/methods/occupancy_visibility.hpp"
#include "mapdiff/methods/registry.hpp"
#include "mapdiff/methods/voxel_traversal.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;
using namespace mapdiff::occupancy;

namespace {

using Key3 = std::tuple<int, int, int>;
Key3 tup(const VoxelKey& k) {
    return {k.x, k.y, k.z};
}

// Random points, a third of them snapped to voxel and block boundaries (where rounding bites).
Eigen::Vector3f random_point(std::mt19937& rng, float extent, float res) {
    std::uniform_real_distribution<float> u(-extent, extent);
    Eigen::Vector3f p(u(rng), u(rng), u(rng));
    const int snap = static_cast<int>(rng() % 6);
    if (snap == 1) p.x() = std::round(p.x() / res) * res;                     // on a voxel face
    if (snap == 2) p = (p / (8 * res)).array().round().matrix() * (8 * res);  // block corner
    return p;
}

// The oracle of cast_visibility: what it computed before block skipping, beam by beam and voxel
// by voxel, each occupied voxel numbered through `occupied`'s hash.
Visibility plain_visibility(const OccupancyMap& map,
                            const VoxelMap<std::uint8_t>& occupied,
                            const std::vector<Eigen::Vector3f>& points,
                            const Eigen::Vector3f& sensor,
                            double max_range_m) {
    Visibility v;
    v.point_observed.assign(points.size(), 0);
    v.voxel_crossed.assign(occupied.size(), 0);
    const auto max_range = static_cast<float>(max_range_m);
    for (std::size_t i = 0; i < points.size(); ++i) {
        Eigen::Vector3f stop = points[i];
        const Eigen::Vector3f d = stop - sensor;
        const float r = d.norm();
        const bool cut = max_range > 0 && r > max_range;
        if (cut) stop = sensor + d * (max_range / r);
        float end_value = std::numeric_limits<float>::quiet_NaN();
        v.voxels_walked +=
            traverse_segment(sensor, stop, map.inv_resolution(), [&](const VoxelKey& k) {
                end_value = map.log_odds(k);
                if (end_value > map.occupied_log_odds()) {
                    const std::int64_t idx = occupied.index_of(k);
                    if (idx >= 0) v.voxel_crossed[static_cast<std::size_t>(idx)] = 1;
                }
                return true;
            });
        v.point_observed[i] = !cut && !std::isnan(end_value);
    }
    return v;
}

VoxelMap<std::uint8_t> numbering(const OccupancyMap& map) {
    VoxelMap<std::uint8_t> occ(map.resolution_m());
    for (const VoxelKey& k : map.occupied_keys()) occ.insert(k);
    return occ;
}

// cast_visibility on one and two threads against the plain walk; `want` is the plain walk's.
void expect_plain_walk(const OccupancyMap& map,
                       const VoxelMap<std::uint8_t>& occ,
                       const std::vector<Eigen::Vector3f>& points,
                       const Eigen::Vector3f& sensor,
                       double max_range,
                       int trial,
                       Visibility& want) {
    want = plain_visibility(map, occ, points, sensor, max_range);
    for (const int threads : {1, 2}) {
        const Visibility got = cast_visibility(map, occ, points, {}, sensor, max_range, threads);
        ASSERT_EQ(got.voxels_walked, want.voxels_walked);
        ASSERT_EQ(got.point_observed, want.point_observed);
        ASSERT_EQ(got.voxel_crossed, want.voxel_crossed) << "trial " << trial;
    }
}

// The free-box walk (cells of 32, blocks of 8 voxels) from a to b visits exactly the plain
// walk's voxels in busy blocks, in order, and counts its steps; `expected` gets those voxels.
template <class BusyBlock, class FreeCell, class FreeBlock>
void box_walk_is_plain(const Eigen::Vector3f& a,
                       const Eigen::Vector3f& b,
                       float inv,
                       BusyBlock&& busy_block,
                       FreeCell&& free_cell,
                       FreeBlock&& free_block,
                       int trial,
                       std::vector<VoxelKey>& expected) {
    expected.clear();
    const std::uint32_t plain = traverse_segment(a, b, inv, [&](const VoxelKey& k) {
        if (busy_block(OccupancyMap::block_of(k))) expected.push_back(k);
        return true;
    });
    std::vector<VoxelKey> got;
    const std::uint32_t count =
        traverse_segment_boxes<3, 5>(a, b, inv, free_cell, free_block, [&](const VoxelKey& k) {
            got.push_back(k);
            return true;
        });
    ASSERT_EQ(count, plain) << "trial " << trial;
    ASSERT_EQ(got.size(), expected.size()) << "trial " << trial;
    for (std::size_t i = 0; i < got.size(); ++i)
        ASSERT_TRUE(got[i] == expected[i]) << "trial " << trial << " voxel " << i;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// The block-skipping walk.

TEST(VoxelTraversalBlocks, VisitsExactlyThePlainWalksVoxelsInTheBlocksItNeeds) {
    std::mt19937 rng(11);
    const float res = 0.075f, inv = 1.0f / res;
    for (int trial = 0; trial < 20000; ++trial) {
        const float extent = trial % 3 == 0 ? 0.5f : 6.0f;
        const Eigen::Vector3f a = random_point(rng, extent, res);
        Eigen::Vector3f b = random_point(rng, extent, res);
        if (trial % 10 == 0) b.z() = a.z();  // planar and axis-parallel segments
        if (trial % 20 == 0) b.y() = a.y();
        if (trial % 97 == 0) b = a;  // a single voxel
        // A random half of the blocks is needed, decided by a hash of the block key.
        const std::uint32_t salt = rng();
        auto needed = [&](const VoxelKey& blk) {
            return ((VoxelKeyHash{}(blk) ^ salt) * 2654435761u >> 7) & 1u;
        };
        std::vector<VoxelKey> expected;
        const std::uint32_t plain = traverse_segment(a, b, inv, [&](const VoxelKey& k) {
            if (needed(OccupancyMap::block_of(k))) expected.push_back(k);
            return true;
        });
        std::vector<VoxelKey> got;
        const std::uint32_t count =
            traverse_segment_blocks<3>(a, b, inv, needed, [&](const VoxelKey& k) {
                got.push_back(k);
                return true;
            });
        ASSERT_EQ(count, plain) << "trial " << trial;
        ASSERT_EQ(got.size(), expected.size()) << "trial " << trial;
        for (std::size_t i = 0; i < got.size(); ++i)
            ASSERT_TRUE(got[i] == expected[i]) << "trial " << trial << " voxel " << i;
    }
}

TEST(VoxelTraversalBlocks, AllOrNothingAndStoppingEarly) {
    std::mt19937 rng(5);
    const float inv = 1.0f / 0.1f;
    for (int trial = 0; trial < 2000; ++trial) {
        const Eigen::Vector3f a = random_point(rng, 4.0f, 0.1f), b = random_point(rng, 4.0f, 0.1f);
        std::vector<VoxelKey> plain, all;
        traverse_segment(a, b, inv, [&](const VoxelKey& k) {
            plain.push_back(k);
            return true;
        });
        traverse_segment_blocks<3>(
            a, b, inv, [](const VoxelKey&) { return true; },
            [&](const VoxelKey& k) {
                all.push_back(k);
                return true;
            });
        ASSERT_EQ(all.size(), plain.size());
        for (std::size_t i = 0; i < all.size(); ++i) ASSERT_TRUE(all[i] == plain[i]);
        std::size_t visits = 0;
        const std::uint32_t none = traverse_segment_blocks<3>(
            a, b, inv, [](const VoxelKey&) { return false; },
            [&](const VoxelKey&) {
                ++visits;
                return true;
            });
        ASSERT_EQ(visits, 0u);
        ASSERT_EQ(none, plain.size());
        // Stopping at the plain walk's middle voxel: the same count as traverse_segment's.
        const std::size_t stop_at = plain.size() / 2;
        std::size_t seen = 0;
        const std::uint32_t stopped = traverse_segment_blocks<3>(
            a, b, inv, [](const VoxelKey&) { return true; },
            [&](const VoxelKey&) { return seen++ != stop_at; });
        ASSERT_EQ(stopped, stop_at + 1);
    }
}

// A random box of keys around c (grown at random up to 5 keys a side) with no busy key in it,
// for the free-box walks: boxes of every shape, entered anywhere.
template <class Busy>
void random_free_box(
    const VoxelKey& c, std::uint32_t salt, Busy&& busy, VoxelKey& lo, VoxelKey& hi) {
    std::int32_t l[3] = {c.x, c.y, c.z}, h[3] = {c.x, c.y, c.z};
    std::uint32_t bits = (VoxelKeyHash{}(c) ^ salt) * 2654435761u;
    for (int round = 0; round < 5; ++round)
        for (int axis = 0; axis < 3; ++axis)
            for (const int side : {-1, 1}) {
                bits = bits * 1664525u + 1013904223u;
                if ((bits >> 28) < 6) continue;  // some sides stop growing
                std::int32_t al[3] = {l[0], l[1], l[2]}, ah[3] = {h[0], h[1], h[2]};
                al[axis] = ah[axis] = side < 0 ? l[axis] - 1 : h[axis] + 1;
                bool free = true;
                for (std::int32_t z = al[2]; z <= ah[2] && free; ++z)
                    for (std::int32_t y = al[1]; y <= ah[1] && free; ++y)
                        for (std::int32_t x = al[0]; x <= ah[0] && free; ++x)
                            free = !busy(VoxelKey{x, y, z});
                if (free) (side < 0 ? l : h)[axis] = al[axis];
            }
    lo = {l[0], l[1], l[2]};
    hi = {h[0], h[1], h[2]};
}

// The walk over free boxes of cells and of blocks (traverse_segment_boxes, what cast_visibility
// uses) against the plain walk: cells and blocks needed at random, each free one standing for a
// random box of free ones around it (block boxes may reach into other cells, never over a
// needed block of a needed cell); the voxels visited in the needed cells' needed blocks and
// the count must be the plain walk's, also when the walk is stopped midway.
TEST(VoxelTraversalBlocks, FreeBoxWalkVisitsThePlainWalksVoxels) {
    std::mt19937 rng(31);
    const float res = 0.075f, inv = 1.0f / res;
    std::size_t boxes = 0, big_boxes = 0;
    for (int trial = 0; trial < 20000; ++trial) {
        const float extent = trial % 3 == 0 ? 0.5f : (trial % 3 == 1 ? 6.0f : 30.0f);
        const Eigen::Vector3f a = random_point(rng, extent, res);
        Eigen::Vector3f b = random_point(rng, extent, res);
        if (trial % 10 == 0) b.z() = a.z();
        if (trial % 20 == 0) b.y() = a.y();
        if (trial % 97 == 0) b = a;
        if (trial % 7 == 0)  // on a cell corner
            b = (b / (32 * res)).array().round().matrix() * (32 * res);
        const std::uint32_t salt = rng(), cell_salt = rng(), box_salt = rng();
        const bool sparse = trial % 4 != 0;
        auto need_cell = [&](const VoxelKey& c) {
            const std::uint32_t h = (VoxelKeyHash{}(c) ^ cell_salt) * 2654435761u >> 9;
            return sparse ? (h % 9u) == 0 : (h & 3u) != 0;
        };
        auto busy_block = [&](const VoxelKey& blk) {
            const VoxelKey cell{blk.x >> 2, blk.y >> 2, blk.z >> 2};
            return need_cell(cell) && ((VoxelKeyHash{}(blk) ^ salt) * 2654435761u >> 7) % 3u == 0;
        };
        auto count_box = [&](const VoxelKey& lo, const VoxelKey& hi) {
            ++boxes;
            big_boxes += (hi.x - lo.x) + (hi.y - lo.y) + (hi.z - lo.z) >= 3;
        };
        auto free_cell = [&](const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) {
            if (need_cell(c)) return false;
            random_free_box(c, box_salt, need_cell, lo, hi);
            count_box(lo, hi);
            return true;
        };
        auto free_block = [&](const VoxelKey& blk, VoxelKey& lo, VoxelKey& hi) {
            if (busy_block(blk)) return false;
            random_free_box(blk, box_salt ^ 0x9e3779b9u, busy_block, lo, hi);
            count_box(lo, hi);
            return true;
        };
        std::vector<VoxelKey> expected;
        ASSERT_NO_FATAL_FAILURE(
            box_walk_is_plain(a, b, inv, busy_block, free_cell, free_block, trial, expected));
        if (!expected.empty()) {
            const std::size_t stop_at = expected.size() / 2;
            std::size_t seen = 0, steps_to_stop = 0;
            traverse_segment(a, b, inv, [&](const VoxelKey& k) {
                ++steps_to_stop;
                if (busy_block(OccupancyMap::block_of(k))) return seen++ != stop_at;
                return true;
            });
            seen = 0;
            const std::uint32_t stopped =
                traverse_segment_boxes<3, 5>(a, b, inv, free_cell, free_block,
                                             [&](const VoxelKey&) { return seen++ != stop_at; });
            ASSERT_EQ(stopped, steps_to_stop) << "trial " << trial;
        }
    }
    EXPECT_GT(big_boxes, boxes / 4);  // the boxes are not just single keys
}

// The same with long crossings: segments of up to 2,600 voxels an axis through boxes of up to
// 16^3 cells (512 voxels a side) around a few needed cells, so that a crossing counts hundreds
// of crossings per axis from SegmentWalk's closed form (an estimate, then corrected); ends on
// the voxel grid too (crossings that land on boundaries exactly).
TEST(VoxelTraversalBlocks, LongBoxCrossingsVisitThePlainWalksVoxels) {
    std::mt19937 rng(47);
    const float res = 0.075f, inv = 1.0f / res;
    std::size_t long_boxes = 0;
    for (int trial = 0; trial < 3000; ++trial) {
        const float extent = trial % 2 == 0 ? 100.0f : 30.0f;
        const Eigen::Vector3f a = random_point(rng, extent, res);
        Eigen::Vector3f b = random_point(rng, extent, res);
        if (trial % 5 == 0) b = (b / res).array().round().matrix() * res;
        if (trial % 11 == 0) b.z() = a.z();
        // A few needed cells along the segment.
        std::vector<VoxelKey> needed;
        for (int k = 0; k < 1 + trial % 6; ++k) {
            const float f = std::uniform_real_distribution<float>(0.0f, 1.0f)(rng);
            needed.push_back(voxel_key(a + f * (b - a), inv / 32));
        }
        auto need_cell = [&](const VoxelKey& c) {
            return std::find(needed.begin(), needed.end(), c) != needed.end();
        };
        auto free_cell = [&](const VoxelKey& c, VoxelKey& lo, VoxelKey& hi) {
            if (need_cell(c)) return false;
            lo = {c.x & ~15, c.y & ~15, c.z & ~15};  // the aligned 16^3 cells around c
            hi = {lo.x + 15, lo.y + 15, lo.z + 15};
            for (const VoxelKey& n : needed)
                if (n.x >= lo.x && n.x <= hi.x && n.y >= lo.y && n.y <= hi.y && n.z >= lo.z &&
                    n.z <= hi.z)
                    lo = hi = c;  // holds a needed cell: c alone
            long_boxes += hi.x > lo.x;
            return true;
        };
        auto busy_block = [&](const VoxelKey& blk) {
            return need_cell({blk.x >> 2, blk.y >> 2, blk.z >> 2}) &&
                   (VoxelKeyHash{}(blk)*2654435761u >> 7) % 2u == 0;
        };
        auto free_block = [&](const VoxelKey& blk, VoxelKey& lo, VoxelKey& hi) {
            lo = hi = blk;
            return !busy_block(blk);
        };
        std::vector<VoxelKey> expected;
        ASSERT_NO_FATAL_FAILURE(
            box_walk_is_plain(a, b, inv, busy_block, free_cell, free_block, trial, expected));
    }
    EXPECT_GT(long_boxes, 3000u);
}

// ---------------------------------------------------------------------------------------------
// The map's block grid and occupied masks.

TEST(OccupancyMapGrid, LookupsAndOccupiedKeysMatchAStdMap) {
    std::mt19937 rng(3);
    OccupancyMap map(0.1);
    std::map<Key3, float> oracle;
    std::vector<VoxelKey> order;  // blocks in creation order
    // A dense room, a sparse far-away scatter (outside any grid the room allows) and rewrites
    // of earlier voxels, occupied and free, interleaved.
    std::uniform_int_distribution<int> room(-60, 60), far(-200000, 200000), value(0, 3);
    const float values[4] = {2.0f, -1.0f, 0.5f, std::numeric_limits<float>::quiet_NaN()};
    for (int i = 0; i < 60000; ++i) {
        VoxelKey k{room(rng), room(rng), room(rng) / 4};
        if (i % 50 == 0) k = {far(rng), far(rng), far(rng)};
        if (i % 7 == 0 && !oracle.empty()) {
            auto it = oracle.begin();
            std::advance(it, static_cast<long>(rng() % std::min<std::size_t>(oracle.size(), 500)));
            k = {std::get<0>(it->first), std::get<1>(it->first), std::get<2>(it->first)};
        }
        const float v = values[value(rng)];
        const VoxelKey blk = OccupancyMap::block_of(k);
        if (std::find(order.begin(), order.end(), blk) == order.end()) order.push_back(blk);
        map.set(k, v);
        oracle[tup(k)] = v;
    }
    ASSERT_EQ(map.block_keys().size(), order.size());
    for (std::size_t b = 0; b < order.size(); ++b) {
        ASSERT_TRUE(map.block_keys()[b] == order[b]);
        ASSERT_EQ(map.block_index(order[b]), static_cast<std::int64_t>(b));
        ASSERT_EQ(map.find_block(order[b]), &map.blocks()[b]);
    }
    // Every voxel set reads back; blocks never created are absent.
    for (const auto& [key, v] : oracle) {
        const VoxelKey k{std::get<0>(key), std::get<1>(key), std::get<2>(key)};
        const float got = map.log_odds(k);
        ASSERT_TRUE(std::isnan(v) ? std::isnan(got) : got == v);
        ASSERT_EQ(map.occupied(k), v > map.occupied_log_odds());
    }
    for (int i = 0; i < 20000; ++i) {
        const VoxelKey blk{room(rng) / 8 + static_cast<int>(rng() % 40) - 20, room(rng) / 8,
                           room(rng) / 8};
        const bool known = std::find(order.begin(), order.end(), blk) != order.end();
        ASSERT_EQ(map.block_index(blk) >= 0, known);
    }
    // Occupied voxels: blocks in creation order, voxels by index in a block (brute force over the
    // log-odds, as occupied_keys() did before the masks).
    std::vector<VoxelKey> expected;
    for (std::size_t b = 0; b < map.blocks().size(); ++b) {
        const VoxelKey base{order[b].x * 8, order[b].y * 8, order[b].z * 8};
        for (int i = 0; i < OccupancyMap::kBlockVoxels; ++i)
            if (map.blocks()[b].log_odds[static_cast<std::size_t>(i)] > map.occupied_log_odds())
                expected.push_back({base.x + (i & 7), base.y + ((i >> 3) & 7), base.z + (i >> 6)});
    }
    const std::vector<VoxelKey> got = map.occupied_keys();
    ASSERT_EQ(got.size(), expected.size());
    ASSERT_EQ(map.occupied_count(), expected.size());
    for (std::size_t i = 0; i < got.size(); ++i) ASSERT_TRUE(got[i] == expected[i]);
    // The ray casting's packed copy: the same numbering (the hash over occupied_keys()) and the
    // same observed voxels, at every voxel set and around them (blocks never created too).
    const BeamIndex index(map);
    const VoxelMap<std::uint8_t> occ = numbering(map);
    for (const auto& [key, v] : oracle) {
        const VoxelKey k{std::get<0>(key), std::get<1>(key), std::get<2>(key)};
        for (const VoxelKey& d :
             {VoxelKey{0, 0, 0}, VoxelKey{1, 0, 0}, VoxelKey{0, -1, 0}, VoxelKey{0, 0, 9}}) {
            const VoxelKey q = k + d;
            ASSERT_EQ(index.occupied_number(map, q), occ.index_of(q));
            ASSERT_EQ(index.observed(map, q), map.observed(q));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Ray casting against the plain walk.

TEST(OccupancyVisibilityFast, SameAsThePlainWalkOnRandomMaps) {
    std::mt19937 rng(17);
    for (int trial = 0; trial < 6; ++trial) {
        const double res = trial % 2 ? 0.075 : 0.2;
        OccupancyMap map(res);
        // A free room with occupied clutter (isolated voxels and slabs), unobserved holes.
        std::uniform_int_distribution<int> u(-40, 40), v(0, 99);
        for (int x = -40; x <= 40; ++x)
            for (int y = -40; y <= 40; ++y)
                for (int z = -10; z <= 10; ++z) {
                    const int r = v(rng);
                    if (r < 3) continue;  // unobserved
                    map.set({x, y, z}, r < 6 || std::abs(x) == 40 || z == -10 ? 2.0f : -1.0f);
                }
        const VoxelMap<std::uint8_t> occ = numbering(map);
        std::vector<Eigen::Vector3f> points;
        const Eigen::Vector3f sensor = random_point(rng, 1.0f, static_cast<float>(res));
        for (int i = 0; i < 3000; ++i)
            points.push_back(
                random_point(rng, 45.0f * static_cast<float>(res), static_cast<float>(res)));
        for (const double max_range : {0.0, 2.0}) {
            Visibility want;
            ASSERT_NO_FATAL_FAILURE(
                expect_plain_walk(map, occ, points, sensor, max_range, trial, want));
        }
        // A numbering of only some occupied voxels (not the map's order) goes through its hash.
        VoxelMap<std::uint8_t> some(res);
        const std::vector<VoxelKey> keys = map.occupied_keys();
        for (std::size_t i = keys.size(); i-- > 0;)
            if (i % 3 == 0) some.insert(keys[i]);
        const Visibility want = plain_visibility(map, some, points, sensor, 0.0);
        const Visibility got = cast_visibility(map, some, points, {}, sensor, 0.0, 2);
        ASSERT_EQ(got.voxel_crossed, want.voxel_crossed);
        // With the map's index built beforehand (as the model keeps it): the same.
        const BeamIndex index(map);
        const Visibility with = cast_visibility(map, occ, points, {}, sensor, 0.0, 2, &index);
        const Visibility without = cast_visibility(map, occ, points, {}, sensor, 0.0, 1);
        ASSERT_EQ(with.voxel_crossed, without.voxel_crossed);
        ASSERT_EQ(with.point_observed, without.point_observed);
        ASSERT_EQ(with.voxels_walked, without.voxels_walked);
    }
}

TEST(OccupancyVisibilityFast, SameAsThePlainWalkOnSparseMaps) {
    // Mostly free space (whole cells of 32 voxels with no occupied voxel, crossed in one step),
    // a few occupied slabs and isolated voxels; then the same with far-apart clusters, so that
    // the cells go through their hash rather than a dense array.
    std::mt19937 rng(31);
    for (int trial = 0; trial < 4; ++trial) {
        const double res = trial % 2 ? 0.075 : 0.2;
        const bool far = trial >= 2;
        OccupancyMap map(res);
        std::uniform_int_distribution<int> v(0, 999);
        const int half = 100;
        for (int x = -half; x <= half; ++x)
            for (int y = -half; y <= half; ++y)
                for (int z = -12; z <= 12; ++z) {
                    const int r = v(rng);
                    if (r < 5) continue;  // unobserved
                    const bool slab = (x == 37 && std::abs(y) < 40) || (z == -12 && x < -60) ||
                                      (y == -71 && z > 0);
                    map.set({x, y, z}, slab || r < 7 ? 2.0f : -1.0f);
                }
        if (far)  // occupied blocks 2^20 voxels away: a box of cells far too large to be dense
            for (int i = 0; i < 50; ++i)
                map.set({(1 << 20) + i * 40, -(1 << 20) + i * 33, i}, 2.0f);
        const VoxelMap<std::uint8_t> occ = numbering(map);
        std::vector<Eigen::Vector3f> points;
        const Eigen::Vector3f sensor = random_point(rng, 2.0f, static_cast<float>(res));
        for (int i = 0; i < 3000; ++i)
            points.push_back(
                random_point(rng, 110.0f * static_cast<float>(res), static_cast<float>(res)));
        for (const double max_range : {0.0, 7.0}) {
            Visibility want;
            ASSERT_NO_FATAL_FAILURE(
                expect_plain_walk(map, occ, points, sensor, max_range, trial, want));
            EXPECT_GT(std::count(want.voxel_crossed.begin(), want.voxel_crossed.end(), 1), 50);
        }
    }
}

TEST(OccupancyVisibilityFast, SameAsThePlainWalkInAHall) {
    // Only a hall's shell and a few pillars occupied (the air unobserved or free): most cells of
    // 32 voxels inside are free, and beams cross boxes of many of them in one step.
    std::mt19937 rng(37);
    for (int trial = 0; trial < 2; ++trial) {
        const double res = 0.1;
        OccupancyMap map(res);
        const int nx = 200, ny = 120, nz = 40;
        auto shell = [&](int x, int y, int z) {
            const bool pillar = (std::abs(x - 60) < 3 || std::abs(x + 60) < 3) && std::abs(y) < 3;
            return x == -nx || x == nx || y == -ny || y == ny || z == -1 || z == nz || pillar;
        };
        for (int x = -nx; x <= nx; ++x)
            for (int y = -ny; y <= ny; ++y)
                for (int z = -1; z <= nz; ++z) {
                    if (shell(x, y, z))
                        map.set({x, y, z}, 2.0f);
                    else if (trial == 1 && (x + y + z) % 5 == 0)
                        map.set({x, y, z}, -1.0f);
                }
        const VoxelMap<std::uint8_t> occ = numbering(map);
        std::vector<Eigen::Vector3f> points;
        const Eigen::Vector3f sensor(0.31f, -0.17f, 1.8f);
        std::uniform_real_distribution<float> ux(-20.5f, 20.5f), uy(-12.5f, 12.5f), uz(-0.3f, 4.2f);
        for (int i = 0; i < 3000; ++i) points.emplace_back(ux(rng), uy(rng), uz(rng));
        for (const double max_range : {0.0, 9.0}) {
            Visibility want;
            ASSERT_NO_FATAL_FAILURE(
                expect_plain_walk(map, occ, points, sensor, max_range, trial, want));
            EXPECT_GT(std::count(want.voxel_crossed.begin(), want.voxel_crossed.end(), 1), 500);
        }
    }
}

TEST(OccupancyVisibilityFast, SameAsThePlainWalkOnASimulatedScene) {
    // The office scenario: a map built from its reference sweep, its first scan cast into it.
    auto sim = sim::simulate_scenario("office", 1, {}, RunContext{});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    OccupancyMap map(0.075);
    const Eigen::Vector3f ref_sensor =
        (sim->stations.front().translation() - sim->reference.origin).cast<float>();
    map.insert_scan(sim->reference.points, ref_sensor, 0.0, 0);
    const VoxelMap<std::uint8_t> occ = numbering(map);
    ASSERT_GT(occ.size(), 1000u);
    const auto& scan = sim->scans.front();
    PointCloud world = transform_to_origin(scan.cloud, scan.estimated_pose, sim->reference.origin);
    const Eigen::Vector3f sensor =
        (scan.estimated_pose.translation() - sim->reference.origin).cast<float>();
    std::vector<Eigen::Vector3f> points;
    for (const auto& p : world.points)
        if (is_finite(p)) points.push_back(p);
    const Visibility want = plain_visibility(map, occ, points, sensor, 0.0);
    const Visibility got = cast_visibility(map, occ, points, {}, sensor, 0.0, 0);
    EXPECT_EQ(got.voxels_walked, want.voxels_walked);
    EXPECT_EQ(got.point_observed, want.point_observed);
    EXPECT_EQ(got.voxel_crossed, want.voxel_crossed);
    EXPECT_GT(std::count(got.voxel_crossed.begin(), got.voxel_crossed.end(), 1), 100);
}

// ---------------------------------------------------------------------------------------------
// The spherical k-NN index against brute force, and the distance stage against the kd-tree it
// replaced.

namespace {

float l2(const Eigen::Vector3f& q, const Eigen::Vector3f& p) {
    float r = 0.0f;
    for (int i = 0; i < 3; ++i) r += (q[i] - p[i]) * (q[i] - p[i]);
    return r;
}

// Brute force: every point of `index` by (squared distance to w, id).
std::vector<std::pair<float, std::uint32_t>> by_distance(const SphericalIndex& index,
                                                         const Eigen::Vector3f& w) {
    std::vector<std::pair<float, std::uint32_t>> all;
    for (std::size_t i = 0; i < index.size(); ++i)
        all.emplace_back(l2(w, index.whitened(i)), index.id(i));
    std::sort(all.begin(), all.end());
    return all;
}

std::vector<Eigen::Vector3f> cloud_around(std::mt19937& rng, std::size_t n, bool flat) {
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    std::vector<Eigen::Vector3f> out;
    for (std::size_t i = 0; i < n; ++i) {
        Eigen::Vector3f p(8 * u(rng), 8 * u(rng), flat ? 0.0f : 3 * u(rng));
        if (i % 5 == 0) p = Eigen::Vector3f(-6.0f, 0.02f * u(rng), 0.5f * u(rng));  // at the seam
        if (i % 11 == 0 && !out.empty()) p = out[rng() % out.size()];               // duplicates
        out.push_back(p);
    }
    return out;
}

}  // namespace

// The inline hypot of to_spherical against the library's std::hypot, bit for bit: random
// magnitudes over the whole float range (both arguments independently scaled, so one may be far
// below the other), subnormals, zeros, values whose squares overflow float (not double), and the
// non-finite ones (handed to the library).
TEST(OccupancyDistanceFast, InlineHypotIsTheLibrarysBitForBit) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> mantissa(-2.0f, 2.0f);
    std::uniform_int_distribution<int> exponent(-149, 127);
    auto same = [](float a, float b) {
        return std::bit_cast<std::uint32_t>(a) == std::bit_cast<std::uint32_t>(b) ||
               (std::isnan(a) && std::isnan(b));
    };
    std::size_t differ = 0;
    for (int i = 0; i < 2'000'000; ++i) {
        const float x = std::ldexp(mantissa(rng), exponent(rng) % (i % 3 == 0 ? 128 : 24));
        const float y = std::ldexp(mantissa(rng), exponent(rng) % (i % 5 == 0 ? 128 : 24));
        differ += !same(hypot_float(x, y), std::hypot(x, y));
    }
    EXPECT_EQ(differ, 0u);
    const float inf = std::numeric_limits<float>::infinity();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    const float big = std::numeric_limits<float>::max();
    const float tiny = std::numeric_limits<float>::denorm_min();
    for (const float x :
         {0.0f, -0.0f, tiny, -tiny, 1e-30f, 1.0f, 3.0f, 1e20f, big, -big, inf, -inf, nan})
        for (const float y : {0.0f, -0.0f, tiny, 1e-38f, 4.0f, -1e19f, big, inf, -inf, nan})
            EXPECT_TRUE(same(hypot_float(x, y), std::hypot(x, y))) << x << " " << y;
}

// The inline atan2 of to_spherical (occupancy_atan.hpp, glibc's fdlibm algorithm): within an ulp
// and a half of the double-precision atan2 (fdlibm's bound is under 1 ulp; this is 2^-24
// relative plus the smallest normal, everywhere), and, against a glibc with the fdlibm atan2f,
// the library's result bit for bit. Random bit patterns (every exponent, subnormals, infinities,
// NaNs), metric coordinates as the whitening sees them, and the special cases.
TEST(OccupancyDistanceFast, InlineAtan2IsTheLibrarysAndWithinAnUlp) {
    std::mt19937 rng(12);
    std::uniform_real_distribution<float> metres(-60.0f, 60.0f);
    const float inf = std::numeric_limits<float>::infinity();
    std::vector<std::pair<float, float>> args;
    for (int i = 0; i < 400'000; ++i)
        args.emplace_back(std::bit_cast<float>(static_cast<std::uint32_t>(rng())),
                          std::bit_cast<float>(static_cast<std::uint32_t>(rng())));
    for (int i = 0; i < 400'000; ++i) args.emplace_back(metres(rng), metres(rng));
    for (const float y : {0.0f, -0.0f, 1.0f, -1.0f, 2.0f, 1e-45f, 1e-30f, 1e30f, inf, -inf})
        for (const float x : {0.0f, -0.0f, 1.0f, -1.0f, 2.0f, 1e-45f, 1e-30f, 1e30f, inf, -inf})
            args.emplace_back(y, x);
    std::size_t differ = 0, outside_bound = 0;
    for (const auto& [y, x] : args) {
        const float ours = atan2_float(y, x);
        const double exact = std::atan2(static_cast<double>(y), static_cast<double>(x));
        if (std::isnan(exact)) {
            outside_bound += !std::isnan(ours);
            continue;
        }
        const auto rounded = static_cast<float>(exact);
        const double ulp = rounded == 0.0f ? 0.0 : std::ldexp(1.0, std::ilogb(rounded) - 23);
        outside_bound += !(std::abs(ours - exact) <= 1.5 * ulp + 1e-38);
        const float lib = std::atan2(y, x);
        differ += std::bit_cast<std::uint32_t>(ours) != std::bit_cast<std::uint32_t>(lib);
    }
    EXPECT_EQ(outside_bound, 0u);
#if defined(__GLIBC__) && __GLIBC__ == 2 && __GLIBC_MINOR__ <= 40
    // glibc computes atan2f with this algorithm on 2.36, where this was checked, and is assumed to
    // up to 2.40; a later one may use another (correctly rounded) algorithm.
    EXPECT_EQ(differ, 0u);
#else
    std::printf("inline atan2 differs from this libm's in the last bit for %zu of %zu\n", differ,
                args.size());
#endif
    // atan alone, through all its reduction intervals.
    std::size_t atan_differ = 0;
    for (int i = 0; i < 400'000; ++i) {
        const float x = std::ldexp(std::uniform_real_distribution<float>(-1, 1)(rng),
                                   static_cast<int>(rng() % 80) - 40);
        atan_differ += std::bit_cast<std::uint32_t>(atan_float(x)) !=
                       std::bit_cast<std::uint32_t>(std::atan(x));
    }
#if defined(__GLIBC__) && __GLIBC__ == 2 && __GLIBC_MINOR__ <= 40
    EXPECT_EQ(atan_differ, 0u);
#else
    (void)atan_differ;
#endif
}

// atan2_float4 (four lanes at once) against atan2_float lane by lane, bit for bit: random bit
// patterns, metric coordinates, ratios at atanf's reduction bounds (7/16, 11/16, 19/16, 39/16)
// and its exits (2^-29, 2^25), and the special cases mixed with ordinary lanes. (Checked once
// further: every float y over x = 1.5, 2^32 lanes, and 8 x 10^6 random pairs; docs/benchmarks.md,
// Round 7.)
TEST(OccupancyDistanceFast, FourLaneAtan2IsTheOneLaneBitForBit) {
    std::mt19937 rng(13);
    std::uniform_real_distribution<float> metres(-60.0f, 60.0f), unit(0.999f, 1.001f);
    const float inf = std::numeric_limits<float>::infinity();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    std::vector<float> ys, xs;
    auto add = [&](float y, float x) {
        ys.push_back(y);
        xs.push_back(x);
    };
    for (int i = 0; i < 200'000; ++i)
        add(std::bit_cast<float>(static_cast<std::uint32_t>(rng())),
            std::bit_cast<float>(static_cast<std::uint32_t>(rng())));
    for (int i = 0; i < 200'000; ++i) add(metres(rng), metres(rng));
    for (const float bound : {7.0f / 16, 11.0f / 16, 19.0f / 16, 39.0f / 16, 0x1p-29f, 0x1p25f})
        for (int i = 0; i < 20'000; ++i) {
            const float x = metres(rng);
            add(x * bound * unit(rng) * (i % 2 ? -1.0f : 1.0f), x);
        }
    const float special[] = {0.0f, -0.0f, 1.0f, -1.0f, 1e-45f, 1e-38f, 3e38f, inf, -inf, nan};
    for (const float y : special)
        for (const float x : special) {
            add(y, x);
            add(metres(rng), x);
            add(y, metres(rng));
        }
    while (ys.size() % 4 != 0) add(metres(rng), metres(rng));
    std::size_t differ = 0;
    for (std::size_t i = 0; i < ys.size(); i += 4) {
        // Shuffled lanes, so special lanes sit beside ordinary ones.
        const std::size_t j = rng() % (ys.size() / 4) * 4;
        const Float4 y = {ys[i], ys[j + 1], ys[i + 2], ys[j + 3]};
        const Float4 x = {xs[i], xs[j + 1], xs[i + 2], xs[j + 3]};
        const Float4 got = atan2_float4(y, x);
        for (int l = 0; l < 4; ++l)
            differ += std::bit_cast<std::uint32_t>(got[l]) !=
                      std::bit_cast<std::uint32_t>(atan2_float(y[l], x[l]));
    }
    EXPECT_EQ(differ, 0u);
}

// Algorithm 2 with p_corr computed once per query (VoxelCorrection) against the formula written
// out per neighbour as before, bit for bit: random differences, ranges below and above the half
// voxel, the correction off, and a zero difference.
TEST(OccupancyDistanceFast, VoxelCorrectionOncePerQueryIsThePerNeighbourFormula) {
    auto per_neighbour = [](const Eigen::Vector3f& diff, float range_m, float half_voxel_m,
                            const SphericalNoise& n) {
        const float length_sq = diff.squaredNorm();
        if (half_voxel_m <= 0.0f || length_sq == 0.0f) return length_sq;
        const float length = std::sqrt(length_sq);
        const float angular = half_voxel_m / std::max(range_m, half_voxel_m);
        const Eigen::Vector3f corr(half_voxel_m / static_cast<float>(n.sigma_range_m),
                                   angular / static_cast<float>(n.sigma_azimuth_rad),
                                   angular / static_cast<float>(n.sigma_elevation_rad));
        const float h = diff.cwiseAbs().dot(corr) / length;
        const float left = std::max(0.0f, length - h);
        return left * left;
    };
    std::mt19937 rng(13);
    std::uniform_real_distribution<float> u(-6.0f, 6.0f), range(0.0f, 40.0f);
    const SphericalNoise noise{0.03, 0.004, 0.006};
    std::size_t differ = 0;
    for (int i = 0; i < 100'000; ++i) {
        const float r = i % 10 == 0 ? 0.01f : range(rng);
        const float half = i % 7 == 0 ? 0.0f : 0.0375f * static_cast<float>(1 + i % 3);
        const VoxelCorrection correction(r, half, noise);
        for (int j = 0; j < 4; ++j) {
            const Eigen::Vector3f d = j == 3 && i % 5 == 0
                                          ? Eigen::Vector3f::Zero()
                                          : Eigen::Vector3f(u(rng), u(rng), u(rng));
            differ += std::bit_cast<std::uint32_t>(correction.distance_sq(d)) !=
                      std::bit_cast<std::uint32_t>(per_neighbour(d, r, half, noise));
        }
    }
    EXPECT_EQ(differ, 0u);
}

TEST(SphericalIndexFast, KnnMatchesBruteForce) {
    std::mt19937 rng(23);
    const SphericalNoise noise{0.05, 0.0175, 0.0175};
    const Eigen::Vector3f sensor(0.1f, -0.2f, 0.3f);
    for (int trial = 0; trial < 8; ++trial) {
        const std::size_t n = trial == 0 ? 1 : (trial == 1 ? 7 : 3000);
        const std::vector<Eigen::Vector3f> set = cloud_around(rng, n, trial == 2);
        const SphericalIndex index(set, sensor, noise, 0.7, trial % 2 ? 2 : 1);
        std::vector<SphericalNeighbor> got;
        for (const Eigen::Vector3f& q : cloud_around(rng, 300, false)) {
            const Eigen::Vector3f w = whiten(to_spherical(q, sensor), noise);
            // By distance, then id (the duplicates tie: the lower id first).
            const auto all = by_distance(index, w);
            for (const std::size_t k : {1u, 4u, 9u}) {
                index.knn(w, k, got);
                ASSERT_EQ(got.size(), std::min(k, all.size()));
                for (std::size_t j = 0; j < got.size(); ++j) {
                    ASSERT_EQ(got[j].distance_sq, all[j].first) << "trial " << trial << " k " << k;
                    ASSERT_EQ(got[j].id, all[j].second) << "trial " << trial << " k " << k;
                    ASSERT_EQ(got[j].id, index.id(got[j].index));
                    ASSERT_EQ(got[j].distance_sq, l2(w, index.whitened(got[j].index)));
                }
                // A bound on the k-th distance changes nothing: the tightest (the k-th itself,
                // which the duplicates tie) and the largest distance of k distinct random points
                // (what distances() passes: the previous query's neighbours).
                if (got.size() < k) continue;
                std::vector<std::size_t> pick(index.size());
                std::iota(pick.begin(), pick.end(), std::size_t{0});
                std::shuffle(pick.begin(), pick.end(), rng);
                float loose = 0.0f;
                for (std::size_t j = 0; j < k; ++j)
                    loose = std::max(loose, l2(w, index.whitened(pick[j])));
                for (const float hint : {all[k - 1].first, loose}) {
                    std::vector<SphericalNeighbor> hinted;
                    index.knn(w, k, hinted, hint);
                    ASSERT_EQ(hinted.size(), got.size());
                    for (std::size_t j = 0; j < got.size(); ++j) {
                        ASSERT_EQ(hinted[j].id, got[j].id) << "trial " << trial << " k " << k;
                        ASSERT_EQ(hinted[j].distance_sq, got[j].distance_sq);
                    }
                }
            }
        }
    }
}

// A hinted search reads only the cells within the hint's root of the query (search_within); on
// a dense LiDAR-like set (rings x azimuth steps, so the grid has hundreds of cells and a tight
// hint spans one to four) the k nearest are still brute force's, by (distance, id): queries a
// few sigmas off the points in range (crossed voxels), on a cell's corner, above the top ring
// and beyond the grid's ends, with the exact k-th distance (which duplicates tie), just above
// it, and a loose hint spanning too many cells (the ring walk).
TEST(SphericalIndexFast, HintedKnnOnADenseRangeImageMatchesBruteForce) {
    std::mt19937 rng(29);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    const SphericalNoise noise{0.05, 0.0087, 0.0087};
    const Eigen::Vector3f sensor(0.0f, 0.0f, 1.8f);
    std::vector<Eigen::Vector3f> set;
    for (int ring = 0; ring < 24; ++ring)
        for (int step = 0; step < 600; ++step) {
            const float el = -0.35f + 0.015f * static_cast<float>(ring);
            const float az = -3.1f + 0.0103f * static_cast<float>(step) + 0.002f * u(rng);
            const float r = 6.0f + 3.0f * std::sin(0.7f * az) + 0.2f * u(rng);
            set.push_back(sensor + r * Eigen::Vector3f(std::cos(el) * std::cos(az),
                                                       std::cos(el) * std::sin(az), std::sin(el)));
            if (step % 37 == 0) set.push_back(set.back());  // duplicates
        }
    const SphericalIndex index(set, sensor, noise, 0.35, 1);
    std::vector<SphericalNeighbor> got, hinted;
    std::size_t tested = 0;
    for (int trial = 0; trial < 600; ++trial) {
        Eigen::Vector3f q = set[rng() % set.size()];
        const Eigen::Vector3f ray = (q - sensor).normalized();
        q += ray * (0.25f * u(rng));                                          // off in range
        if (trial % 7 == 0) q += Eigen::Vector3f(0.0f, 0.0f, 1.5f + u(rng));  // above the rings
        if (trial % 11 == 0) q = sensor + Eigen::Vector3f(-9.0f, 0.01f * u(rng), 0.2f * u(rng));
        const Eigen::Vector3f w = whiten(to_spherical(q, sensor), noise);
        const auto all = by_distance(index, w);
        for (const std::size_t k : {1u, 4u, 9u}) {
            const float kth = all[k - 1].first;
            for (const float hint :
                 {kth, std::nextafter(kth, 1e30f), kth * 1.5f + 0.1f, kth * 400.0f + 100.0f}) {
                index.knn(w, k, hinted, hint);
                ASSERT_EQ(hinted.size(), k);
                for (std::size_t j = 0; j < k; ++j) {
                    ASSERT_EQ(hinted[j].distance_sq, all[j].first) << "trial " << trial;
                    ASSERT_EQ(hinted[j].id, all[j].second) << "trial " << trial;
                }
                ++tested;
            }
            index.knn(w, k, got);
            ASSERT_EQ(got.size(), k);
            EXPECT_EQ(got.back().id, all[k - 1].second);
        }
    }
    EXPECT_EQ(tested, 600u * 3 * 4);
}

TEST(OccupancyDistanceFast, SameScoresAsTheKdTreeOnASimulatedScene) {
    // The office scenario: the appearing side (scan points against the map's occupied voxels) and
    // the disappearing side (the voxels against the scan), scored as before through a KdTree.
    auto sim = sim::simulate_scenario("office", 1, {}, RunContext{});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    OccupancyMap map(0.075);
    map.insert_scan(sim->reference.points,
                    (sim->stations.front().translation() - sim->reference.origin).cast<float>(),
                    0.0, 0);
    std::vector<Eigen::Vector3f> centres;
    for (const VoxelKey& k : map.occupied_keys()) centres.push_back(map.centre(k));
    const auto& scan = sim->scans.front();
    const PointCloud world =
        transform_to_origin(scan.cloud, scan.estimated_pose, sim->reference.origin);
    const Eigen::Vector3f sensor =
        (scan.estimated_pose.translation() - sim->reference.origin).cast<float>();
    DistanceConfig config;
    config.noise = {0.05, 0.0175, 0.0175};
    config.half_voxel_m = 0.0375f;
    auto kdtree_scores = [&](const SphericalIndex& index,
                             std::span<const Eigen::Vector3f> queries) {
        std::vector<Eigen::Vector3f> w(index.size());
        for (std::size_t i = 0; i < w.size(); ++i) w[i] = index.whitened(i);
        const KdTree tree(w, 16, 1);
        std::vector<float> out;
        std::vector<Neighbor> nb;
        for (const Eigen::Vector3f& q : queries) {
            if (!is_finite(q)) {
                out.push_back(std::numeric_limits<float>::quiet_NaN());
                continue;
            }
            const Eigen::Vector3f s = to_spherical(q, sensor), wq = whiten(s, config.noise);
            tree.knn(wq, 4, nb);
            float best = std::numeric_limits<float>::infinity();
            for (const Neighbor& n : nb)
                best =
                    std::min(best, corrected_distance_sq(wq - w[static_cast<std::size_t>(n.index)],
                                                         s.x(), config.half_voxel_m, config.noise));
            out.push_back(best);
        }
        return out;
    };
    const double seam = std::min(std::numbers::pi, 40 * 0.0175);
    const SphericalIndex map_index(centres, sensor, config.noise, seam, 2);
    const std::vector<float> appearing = distances(map_index, world.points, {}, sensor, config, 2);
    const std::vector<float> want_appearing = kdtree_scores(map_index, world.points);
    const SphericalIndex scan_index(world.points, sensor, config.noise, seam, 1);
    const std::vector<float> gone = distances(scan_index, centres, {}, sensor, config, 1);
    const std::vector<float> want_gone = kdtree_scores(scan_index, centres);
    ASSERT_EQ(appearing.size(), want_appearing.size());
    std::size_t over = 0;
    for (std::size_t i = 0; i < appearing.size(); ++i) {
        if (std::isnan(want_appearing[i])) {
            ASSERT_TRUE(std::isnan(appearing[i]));
            continue;
        }
        ASSERT_EQ(appearing[i], want_appearing[i]) << "scan point " << i;
        over += appearing[i] > 16.0f;
    }
    for (std::size_t i = 0; i < gone.size(); ++i) ASSERT_EQ(gone[i], want_gone[i]) << "voxel " << i;
    EXPECT_GT(over, 100u);  // the scene has changes: the comparison covers large scores too
}

// ---------------------------------------------------------------------------------------------
// Culling: culled_distances against distances() over the index of the whole set, bit for bit.

namespace {

// Same floats, NaN for NaN.
void expect_same_scores(const std::vector<float>& got,
                        const std::vector<float>& want,
                        const std::string& what) {
    ASSERT_EQ(got.size(), want.size()) << what;
    for (std::size_t i = 0; i < got.size(); ++i) {
        if (std::isnan(want[i])) {
            ASSERT_TRUE(std::isnan(got[i])) << what << " query " << i;
            continue;
        }
        ASSERT_EQ(got[i], want[i]) << what << " query " << i;
    }
}

// The full path and the culled one on the same inputs; the culled path's statistics.
CullStats compare_culled(std::span<const Eigen::Vector3f> set,
                         std::span<const Eigen::Vector3f> queries,
                         std::span<const std::uint8_t> observed,
                         const Eigen::Vector3f& sensor,
                         const DistanceConfig& config,
                         double seam,
                         int threads,
                         const std::string& what) {
    const SphericalIndex full(set, sensor, config.noise, seam, threads);
    const std::vector<float> want = distances(full, queries, observed, sensor, config, threads);
    CullStats stats;
    const std::vector<float> got =
        culled_distances(set, queries, observed, sensor, config, seam, threads, &stats);
    expect_same_scores(got, want, what);
    return stats;
}

// Occupied voxel centres of a room (floor, ceiling, walls) with random boxes in it.
std::vector<Eigen::Vector3f> room_voxels(std::mt19937& rng, float res) {
    std::vector<Eigen::Vector3f> out;
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const int nx = 120, ny = 80, nz = 40;
    auto add = [&](int x, int y, int z) {
        out.emplace_back((x + 0.5f) * res, (y + 0.5f) * res, (z + 0.5f) * res);
    };
    for (int x = -nx / 2; x < nx / 2; ++x)
        for (int y = -ny / 2; y < ny / 2; ++y) {
            add(x, y, -1);
            add(x, y, nz);
        }
    for (int z = 0; z < nz; ++z) {
        for (int x = -nx / 2; x < nx / 2; ++x) {
            add(x, -ny / 2, z);
            add(x, ny / 2 - 1, z);
        }
        for (int y = -ny / 2; y < ny / 2; ++y) {
            add(-nx / 2, y, z);
            add(nx / 2 - 1, y, z);
        }
    }
    for (int b = 0; b < 6; ++b) {  // crates, their faces
        const int x0 = static_cast<int>(u(rng) * 90) - 45, y0 = static_cast<int>(u(rng) * 60) - 30;
        const int s = 4 + static_cast<int>(u(rng) * 10);
        for (int x = x0; x < x0 + s; ++x)
            for (int y = y0; y < y0 + s; ++y)
                for (int z = 0; z < s; ++z)
                    if (x == x0 || x == x0 + s - 1 || y == y0 || y == y0 + s - 1 || z == s - 1)
                        add(x, y, z);
    }
    return out;
}

}  // namespace

TEST(OccupancyCullFast, SameScoresAsTheFullIndexOnRandomRooms) {
    // Scans of a few elevation bands (a spinning LiDAR's -25..+2 deg, a camera's +-20 deg, a
    // full sphere), points on the room's surfaces with noise and new objects in free space.
    std::mt19937 rng(41);
    std::normal_distribution<float> noise(0.0f, 0.02f);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const float res = 0.1f;
    bool culled_some = false, second_pass = false, full_pass = false, decided_alone = false;
    for (int trial = 0; trial < 12; ++trial) {
        const std::vector<Eigen::Vector3f> set = room_voxels(rng, res);
        const Eigen::Vector3f sensor(u(rng) * 4 - 2, u(rng) * 3 - 1.5f, 0.5f + u(rng) * 2.5f);
        const double band[3][2] = {{-25, 2}, {-20, 20}, {-90, 90}};
        const auto& b = band[trial % 3];
        std::vector<Eigen::Vector3f> queries;
        std::vector<std::uint8_t> observed;
        for (int i = 0; i < 1500; ++i) {
            const double el = (b[0] + (b[1] - b[0]) * u(rng)) * std::numbers::pi / 180;
            const double az = (2 * u(rng) - 1) * std::numbers::pi;
            const Eigen::Vector3f dir(static_cast<float>(std::cos(el) * std::cos(az)),
                                      static_cast<float>(std::cos(el) * std::sin(az)),
                                      static_cast<float>(std::sin(el)));
            // At the range of the nearest of 200 random room voxels within 6 deg of the
            // direction (near a surface), or a point in free space.
            float best = std::numeric_limits<float>::infinity();
            for (int s = 0; s < 200; ++s) {
                const Eigen::Vector3f d = set[rng() % set.size()] - sensor;
                if (d.normalized().dot(dir) > 0.995f) best = std::min(best, d.norm());
            }
            const float r = i % 10 == 0 || !std::isfinite(best) ? 0.5f + 5 * u(rng) : best;
            Eigen::Vector3f q = sensor + dir * (r + noise(rng));
            if (i % 97 == 0) q = Eigen::Vector3f::Constant(std::numeric_limits<float>::quiet_NaN());
            queries.push_back(q);
            observed.push_back(i % 13 != 0);
        }
        if (trial == 5) queries.push_back(set[17]);  // a query exactly on a voxel centre
        if (trial == 5) observed.push_back(1);
        for (const int k : {1, 4, 9}) {
            DistanceConfig config;
            config.noise = {0.05, 0.0175, 0.0175};
            config.k = k;
            config.half_voxel_m = trial % 2 ? res / 2 : 0.0f;
            // Margins from none (many queries need the second pass) to the default.
            config.cull_margin =
                static_cast<float>((trial + k) % 4 == 0 ? 0 : 2 * ((trial + k) % 4));
            const double seam = trial % 4 == 0 ? 0.7 : 0.0;
            const CullStats st =
                compare_culled(set, queries, observed, sensor, config, seam, 1 + trial % 2,
                               "trial " + std::to_string(trial) + " k " + std::to_string(k));
            culled_some = culled_some || st.indexed < st.set_points;
            second_pass = second_pass || (st.fallback > 0 && !st.full_index);
            full_pass = full_pass || st.full_index;
            decided_alone = decided_alone || st.fallback < st.queries;
        }
    }
    // Every path was taken (the full index where the culled one held fewer than k points).
    EXPECT_TRUE(culled_some);
    EXPECT_TRUE(second_pass);
    EXPECT_TRUE(decided_alone);
    // A set with fewer than k points in the queries' box: the full index decides.
    const std::vector<Eigen::Vector3f> far = {{0, 0, 10}, {0.1f, 0, 10}, {5, 0, 0.1f}};
    const std::vector<Eigen::Vector3f> q = {{5, 0.2f, 0}, {4, 0, 0}};
    DistanceConfig config;
    config.k = 4;
    const CullStats st = compare_culled(far, q, {}, Eigen::Vector3f::Zero(), config, 0.0, 1, "few");
    EXPECT_TRUE(st.full_index || full_pass);
    // No queries, an empty set.
    compare_culled(far, {}, {}, Eigen::Vector3f::Zero(), config, 0.0, 1, "no queries");
    compare_culled({}, q, {}, Eigen::Vector3f::Zero(), config, 0.0, 1, "empty set");
}

TEST(OccupancyCullFast, SetReachScoresAsTheSetCopiedOut) {
    // culled_distances over the whole set with set_reach_m against the full index over the set
    // points within reach copied out in order (what the detector did before): the same scores,
    // bit for bit, also where the reach cuts into the queries' neighbours, leaves fewer than k
    // (the full index decides) or none.
    std::mt19937 rng(43);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::normal_distribution<float> noise(0.0f, 0.02f);
    const float res = 0.1f;
    bool cut_some = false, full_pass = false, second_pass = false;
    for (int trial = 0; trial < 8; ++trial) {
        const std::vector<Eigen::Vector3f> set = room_voxels(rng, res);
        const Eigen::Vector3f sensor(u(rng) * 4 - 2, u(rng) * 3 - 1.5f, 0.5f + u(rng) * 2.5f);
        std::vector<Eigen::Vector3f> queries;
        for (int i = 0; i < 800; ++i) {
            // Near a random voxel, or in free space.
            const Eigen::Vector3f& v = set[rng() % set.size()];
            const Eigen::Vector3f off(noise(rng), noise(rng), noise(rng));
            queries.push_back(i % 8 == 0 ? Eigen::Vector3f(sensor + (v - sensor) * u(rng))
                                         : Eigen::Vector3f(v + off));
        }
        // Reaches from beyond the room to a few voxels only (fewer than k: the full index).
        const float reach[8] = {1e4f, 8.0f, 5.0f, 3.0f, 2.0f, 1.2f, 0.7f, 0.0f};
        DistanceConfig config;
        config.noise = {0.05, 0.0175, 0.0175};
        config.k = trial % 2 ? 4 : 1;
        config.half_voxel_m = trial % 3 ? res / 2 : 0.0f;
        config.set_reach_m = reach[trial];
        config.cull_margin = trial % 4 == 3 ? 0.0f : 8.0f;
        std::vector<Eigen::Vector3f> within;
        for (const Eigen::Vector3f& p : set)
            if ((p - sensor).squaredNorm() <= config.set_reach_m * config.set_reach_m)
                within.push_back(p);
        cut_some = cut_some || (within.size() < set.size() && !within.empty());
        const double seam = trial % 2 ? 0.7 : 0.0;
        DistanceConfig plain = config;
        plain.set_reach_m = std::numeric_limits<float>::infinity();
        const SphericalIndex full(within, sensor, config.noise, seam, 1);
        const std::vector<float> want = distances(full, queries, {}, sensor, plain, 1);
        CullStats st;
        const std::vector<float> got =
            culled_distances(set, queries, {}, sensor, config, seam, 1 + trial % 2, &st);
        expect_same_scores(got, want, "reach trial " + std::to_string(trial));
        full_pass = full_pass || st.full_index;
        second_pass = second_pass || (st.fallback > 0 && !st.full_index);
    }
    EXPECT_TRUE(cut_some);
    EXPECT_TRUE(full_pass);
    EXPECT_TRUE(second_pass);
}

namespace {

// Scenario check: a map from the reference scans (each cast from its station), the first scan's
// observed points against its occupied voxels, culled and full.
void expect_culled_on_scenario(const std::string& name,
                               const sim::ScenarioSettings& settings,
                               double expect_culled_below) {
    auto sim = sim::simulate_scenario(name, 1, settings, RunContext{});
    ASSERT_TRUE(sim.ok()) << sim.error().message;
    OccupancyMap map(0.075);
    if (sim->reference_scans.empty()) {
        map.insert_scan(sim->reference.points,
                        (sim->stations.front().translation() - sim->reference.origin).cast<float>(),
                        0.0, 0);
    } else {
        for (std::size_t k = 0; k < sim->reference_scans.size(); ++k) {
            const PointCloud c = transform_to_origin(sim->reference_scans[k], sim->stations[k],
                                                     sim->reference.origin);
            map.insert_scan(c.points,
                            (sim->stations[k].translation() - sim->reference.origin).cast<float>(),
                            0.0, 0);
        }
    }
    std::vector<Eigen::Vector3f> centres;
    const std::vector<VoxelKey> keys = map.occupied_keys();
    for (const VoxelKey& k : keys) centres.push_back(map.centre(k));
    const std::vector<SetGroup> blocks = runs_by_block(keys, centres);
    for (const auto& scan : {sim->scans.front(), sim->scans.back()}) {
        const PointCloud world =
            transform_to_origin(scan.cloud, scan.estimated_pose, sim->reference.origin);
        const Eigen::Vector3f sensor =
            (scan.estimated_pose.translation() - sim->reference.origin).cast<float>();
        const Visibility vis =
            cast_visibility(map, numbering(map), world.points, {}, sensor, 0.0, 2);
        DistanceConfig config;
        config.noise = {0.05, 0.0175, 0.0175};
        config.half_voxel_m = 0.0375f;
        config.set_groups = blocks;  // as detect culls: by map block
        const double seam = std::min(std::numbers::pi, 40 * 0.0175);
        const CullStats st = compare_culled(centres, world.points, vis.point_observed, sensor,
                                            config, seam, 2, name);
        EXPECT_GT(st.queries, 1000u) << name;
        EXPECT_LT(static_cast<double>(st.indexed),
                  expect_culled_below * static_cast<double>(st.set_points) * 1.5)
            << name;
        std::printf(
            "%s: %zu of %zu voxels indexed (%zu left out by block), %zu of %zu queries "
            "needed the second pass%s\n",
            name.c_str(), st.indexed, st.set_points, st.grouped_out, st.fallback, st.queries,
            st.full_index ? " (full index)" : "");
    }
}

}  // namespace

TEST(OccupancyCullFast, SameScoresAsTheFullIndexOnTheOfficeAndPlant) {
    // The office's tilting UTM-30LX and the plant's sweeping one see nearly the whole sphere, so
    // little is culled there; the check is that nothing changes.
    expect_culled_on_scenario("office", {}, 1.0);
    expect_culled_on_scenario(
        "plant", {{"reference_spacing_m", "30"}, {"frames", "2"}, {"sweep_period_s", "1"}}, 1.0);
}

// Local culling (occupancy_cull.hpp): the bounds of a box hold the floats of every point in it,
// the cells' test is a lower bound, and culled_distances with runs by block is still the full
// index's, bit for bit.

namespace {

// The whitened floats the index holds for p: whiten_with_copy's main point and, within the seam
// margin, its copy (whiten with the point's cosine, the azimuth shifted by -+2 pi).
std::vector<Eigen::Vector3f> indexed_floats(const Eigen::Vector3f& p,
                                            const Eigen::Vector3f& sensor,
                                            const SphericalNoise& noise,
                                            float margin) {
    const auto pi = static_cast<float>(std::numbers::pi);
    const Eigen::Vector3f s = to_spherical(p, sensor);
    const float c = std::cos(s.z());
    std::vector<Eigen::Vector3f> out{whiten(s, c, noise)};
    if (s.y() > pi - margin) out.push_back(whiten({s.x(), s.y() - 2 * pi, s.z()}, c, noise));
    if (s.y() < -pi + margin) out.push_back(whiten({s.x(), s.y() + 2 * pi, s.z()}, c, noise));
    return out;
}

bool holds(const WhitenedBounds& b, const Eigen::Vector3f& w) {
    if (!(w.x() >= b.r_lo && w.x() <= b.r_hi && w.z() >= b.e_lo && w.z() <= b.e_hi)) return false;
    if (b.arcs == 0) return true;
    for (int a = 0; a < b.arcs; ++a)
        if (w.y() >= b.u_lo[a] && w.y() <= b.u_hi[a]) return true;
    return false;
}

// Points of box [lo, hi]: its corners, points on its faces and edges, random inner points.
std::vector<Eigen::Vector3f> box_points(const Eigen::Vector3f& lo,
                                        const Eigen::Vector3f& hi,
                                        std::mt19937& rng,
                                        int inner) {
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::vector<Eigen::Vector3f> out;
    for (int c = 0; c < 8; ++c)
        out.emplace_back(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(), c & 4 ? hi.z() : lo.z());
    for (int i = 0; i < inner; ++i) {
        Eigen::Vector3f p;
        for (int a = 0; a < 3; ++a) p[a] = lo[a] + (hi[a] - lo[a]) * u(rng);
        if (i % 3 == 0) p[i % 9 / 3] = (i & 1) ? hi[i % 9 / 3] : lo[i % 9 / 3];  // on a face
        out.push_back(p.cwiseMax(lo).cwiseMin(hi));
    }
    return out;
}

}  // namespace

TEST(OccupancyCullFast, WhitenedBoundsHoldEveryPointsFloats) {
    // Boxes anywhere around the sensor: far and near, around the sensor's vertical, across the
    // seam (y = 0 behind the sensor), touching it, straddling the horizon, tiny and large; every
    // point's whitened floats (and seam copy) inside the bounds, and the bounds not loose.
    std::mt19937 rng(61);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const SphericalNoise noise{0.05, 0.0175, 0.0175};
    int seam_boxes = 0, vertical_boxes = 0, checked = 0;
    for (int t = 0; t < 4000; ++t) {
        const Eigen::Vector3f sensor(u(rng) * 10 - 5, u(rng) * 10 - 5, u(rng) * 3);
        const float size = t % 5 == 0 ? 1e-3f : (t % 5 == 1 ? 3.0f : 0.6f);
        Eigen::Vector3f lo;
        switch (t % 4) {
            case 0:  // anywhere within 30 m
                lo = sensor + Eigen::Vector3f(u(rng) * 60 - 30, u(rng) * 60 - 30, u(rng) * 8 - 4);
                break;
            case 1:  // behind the sensor, across y = sensor y or touching it
                lo = sensor + Eigen::Vector3f(-1 - u(rng) * 20, t % 8 == 1 ? 0.0f : -size * u(rng),
                                              u(rng) * 4 - 2);
                break;
            case 2:  // around or next to the sensor's vertical (the sensor inside the box)
                lo = sensor - Eigen::Vector3f(u(rng), u(rng), u(rng)) * size;
                break;
            default:  // at the horizon, near the seam copies' margin
                lo = sensor + Eigen::Vector3f(-5 - u(rng) * 5, (u(rng) - 0.5f) * 8, -size / 2);
        }
        const Eigen::Vector3f hi = lo + Eigen::Vector3f(u(rng), u(rng), u(rng)) * size;
        const float margin = t % 3 == 0 ? 0.7f : (t % 3 == 1 ? 0.0f : 3.0f);
        const WhitenedBounds b = whitened_bounds(lo, hi, sensor, noise, margin);
        seam_boxes += b.arcs >= 2;
        vertical_boxes += b.arcs == 0;
        for (const Eigen::Vector3f& p : box_points(lo, hi, rng, 40))
            for (const Eigen::Vector3f& w : indexed_floats(p, sensor, noise, margin)) {
                ASSERT_TRUE(holds(b, w))
                    << "box " << t << " point " << p.transpose() << " whitened " << w.transpose();
                ++checked;
            }
        // Not loose: the range interval within the box's diagonal (plus slack) of its width.
        const float diagonal = (hi - lo).norm() / 0.05f;
        ASSERT_LE(b.r_hi - b.r_lo, diagonal * 1.001 + 1e-3 * b.r_hi + 1e-3) << "box " << t;
        ASSERT_LE(b.e_hi - b.e_lo, std::numbers::pi / 0.0175 + 0.1) << "box " << t;
    }
    EXPECT_GT(seam_boxes, 100);
    EXPECT_GT(vertical_boxes, 100);
    EXPECT_GT(checked, 100000);
}

TEST(OccupancyCullFast, QueryCellsClearOfIsALowerBound) {
    // Wherever clear_of says a box is clear, every query is at least its need from each of the
    // box's points' whitened floats (brute force); and it does say so for boxes far away.
    std::mt19937 rng(67);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    const SphericalNoise noise{0.05, 0.0175, 0.0175};
    int clear = 0, not_clear = 0;
    for (int t = 0; t < 60; ++t) {
        const Eigen::Vector3f sensor(u(rng) * 2, u(rng) * 2, 1.5f);
        std::vector<Eigen::Vector3f> queries;
        std::vector<float> need;
        for (int i = 0; i < 300; ++i) {
            const Eigen::Vector3f p =
                sensor + Eigen::Vector3f(u(rng) * 16 - 8, u(rng) * 16 - 8, u(rng) * 4 - 2);
            queries.push_back(whiten(to_spherical(p, sensor), noise));
            // Needs from none to large; some points not queries.
            need.push_back(i % 7 == 0 ? -1.0f : (t % 3 == 0 ? 8.0f : 40 * u(rng) * u(rng)));
        }
        const QueryCells cells(queries, need);
        for (int g = 0; g < 200; ++g) {
            const Eigen::Vector3f lo =
                sensor + Eigen::Vector3f(u(rng) * 20 - 10, u(rng) * 20 - 10, u(rng) * 6 - 3);
            const Eigen::Vector3f hi = lo + Eigen::Vector3f(u(rng), u(rng), u(rng)) * 0.6f;
            const float margin = g % 2 ? 0.7f : 0.0f;
            if (!cells.clear_of(whitened_bounds(lo, hi, sensor, noise, margin))) {
                ++not_clear;
                continue;
            }
            ++clear;
            for (const Eigen::Vector3f& p : box_points(lo, hi, rng, 20))
                for (const Eigen::Vector3f& w : indexed_floats(p, sensor, noise, margin))
                    for (std::size_t i = 0; i < queries.size(); ++i) {
                        if (need[i] < 0) continue;
                        ASSERT_GE((queries[i] - w).cast<double>().norm(), need[i])
                            << "trial " << t << " box " << g << " query " << i;
                    }
        }
    }
    EXPECT_GT(clear, 1000);
    EXPECT_GT(not_clear, 1000);
    // No queries: everything is clear.
    const std::vector<Eigen::Vector3f> none;
    const WhitenedBounds b = whitened_bounds({1, 1, 1}, {2, 2, 2}, {0, 0, 0}, noise, 0.0f);
    EXPECT_TRUE(QueryCells(none, std::vector<float>{}).clear_of(b));
}

TEST(OccupancyCullFast, RunsByBlockHoldTheirCentresInOrder) {
    std::mt19937 rng(71);
    OccupancyMap map(0.1);
    std::uniform_int_distribution<int> key(-40, 40);
    for (int i = 0; i < 5000; ++i) map.set({key(rng), key(rng), key(rng) / 4}, 2.0f);
    const std::vector<VoxelKey> keys = map.occupied_keys();
    std::vector<Eigen::Vector3f> centres;
    for (const VoxelKey& k : keys) centres.push_back(map.centre(k));
    const std::vector<SetGroup> runs = runs_by_block(keys, centres);
    ASSERT_FALSE(runs.empty());
    std::uint32_t next = 0;
    for (const SetGroup& g : runs) {
        ASSERT_EQ(g.begin, next);
        ASSERT_LT(g.begin, g.end);
        next = g.end;
        for (std::uint32_t i = g.begin; i < g.end; ++i) {
            ASSERT_TRUE(OccupancyMap::block_of(keys[i]) == OccupancyMap::block_of(keys[g.begin]));
            ASSERT_TRUE((centres[i].array() >= g.lo.array()).all());
            ASSERT_TRUE((centres[i].array() <= g.hi.array()).all());
        }
        ASSERT_LE((g.hi - g.lo).maxCoeff(), 0.7f + 1e-5f);  // within one 8^3 block
    }
    EXPECT_EQ(next, keys.size());
    EXPECT_LE(runs.size(), map.block_count());  // occupied_keys comes grouped by block
}

TEST(OccupancyCullFast, BlockCullingScoresAsTheFullIndex) {
    // A room as an occupancy map (its keys by block, as detect sees them) and scans that stress
    // the culling by block: queries on the surfaces, queries at 0.5 to 3 margins off them (new
    // objects in free space, near the cull boundaries), a sensor inside an occupied block (next
    // to a crate's face), the seam behind it crossing a wall, margins from none to the default.
    std::mt19937 rng(73);
    std::uniform_real_distribution<float> u(0.0f, 1.0f);
    std::normal_distribution<float> noise(0.0f, 0.02f);
    const float res = 0.1f;
    bool grouped = false, second = false, decided = false;
    for (int trial = 0; trial < 8; ++trial) {
        OccupancyMap map(res);
        for (const Eigen::Vector3f& c : room_voxels(rng, res)) map.set(map.key_of(c), 2.0f);
        // A small crate whose block holds the sensor.
        Eigen::Vector3f sensor(u(rng) * 4 - 2, u(rng) * 3 - 1.5f, 0.5f + u(rng) * 2.0f);
        if (trial % 2 == 0) {
            const VoxelKey k = map.key_of(sensor);
            for (int dx = 1; dx <= 2; ++dx)
                for (int dy = -2; dy <= 2; ++dy)
                    for (int dz = -2; dz <= 2; ++dz) map.set({k.x + dx, k.y + dy, k.z + dz}, 2.0f);
        }
        const std::vector<VoxelKey> keys = map.occupied_keys();
        std::vector<Eigen::Vector3f> set;
        for (const VoxelKey& k : keys) set.push_back(map.centre(k));
        const std::vector<SetGroup> runs = runs_by_block(keys, set);
        DistanceConfig config;
        config.noise = {0.05, 0.0175, 0.0175};
        config.k = trial % 3 == 0 ? 1 : 4;
        config.half_voxel_m = trial % 2 ? res / 2 : 0.0f;
        const float margins[4] = {8.0f, 2.0f, 0.0f, 5.0f};
        config.cull_margin = margins[trial % 4];
        config.set_groups = runs;
        // Few queries, from the surfaces within 60 deg of one direction (most blocks elsewhere
        // are left out, some close to the queries in free space).
        const double heading = u(rng) * 2 * std::numbers::pi;
        const Eigen::Vector3f ahead(static_cast<float>(std::cos(heading)),
                                    static_cast<float>(std::sin(heading)), 0.0f);
        std::vector<Eigen::Vector3f> queries;
        for (int i = 0; i < 400; ++i) {
            Eigen::Vector3f v = set[rng() % set.size()];
            while ((v - sensor).normalized().dot(ahead) < 0.5f) v = set[rng() % set.size()];
            const Eigen::Vector3f dir = (v - sensor).normalized();
            float along = noise(rng);  // on the surface, along the beam
            if (i % 4 == 1) along = -(0.5f + 2.5f * u(rng)) * config.cull_margin * 0.05f;
            if (i % 4 == 2) along = -u(rng) * (v - sensor).norm();  // free space
            Eigen::Vector3f q = v + dir * along;
            if (i % 16 == 3) q = sensor + Eigen::Vector3f(-3 - u(rng) * 3, noise(rng), noise(rng));
            queries.push_back(q);
        }
        const double seam = trial % 3 == 1 ? 0.0 : 0.7;
        const CullStats st = compare_culled(set, queries, {}, sensor, config, seam, 1 + trial % 2,
                                            "block trial " + std::to_string(trial));
        grouped = grouped || st.grouped_out > 0;
        second = second || (st.fallback > 0 && !st.full_index);
        decided = decided || st.fallback < st.queries;
    }
    EXPECT_TRUE(grouped);
    EXPECT_TRUE(second);
    EXPECT_TRUE(decided);
}

TEST(OccupancyFast, ResultSharesTheModelsCentres) {
    // The reference side's entries are the model's occupied voxel centres, in the model's order:
    // shared with the result (no copy per detect), and kept alive by it after the model is gone.
    PointCloud reference;
    for (int y = -20; y <= 20; ++y)
        for (int z = -10; z <= 10; ++z)
            reference.points.emplace_back(3.0f, 0.05f * static_cast<float>(y),
                                          0.05f * static_cast<float>(z));
    PointCloud scan = reference;
    for (Eigen::Vector3f& p : scan.points)  // a part of the wall gone: beams to a wall behind
        if (std::abs(p.y()) < 0.45f && std::abs(p.z()) < 0.45f) p *= 5.0f / 3.0f;
    Config config;
    config.reference_origin = "0 0 0";
    config.ground = false;
    config.clusters = false;  // the gone voxels are those with D^2 > threshold
    auto model = std::make_unique<occupancy::Model>(build(reference, config, RunContext{}).value());
    auto result = detect(*model, scan, config, RunContext{});
    ASSERT_TRUE(result.ok()) << result.error().message;
    ASSERT_EQ(result->reference_points.size(), model->centres->size());
    EXPECT_EQ(result->reference_points.data(), model->centres->data());
    const std::vector<Eigen::Vector3f> centres = *model->centres;
    model.reset();
    ASSERT_EQ(result->reference_points.size(), centres.size());
    for (std::size_t v = 0; v < centres.size(); ++v)
        ASSERT_EQ(result->reference_points[v], centres[v]) << v;
    // It reads as a span and copies into a vector as before.
    const std::span<const Eigen::Vector3f> view = result->reference_points;
    const std::vector<Eigen::Vector3f> copy = result->reference_points;
    EXPECT_EQ(view.size(), centres.size());
    EXPECT_EQ(copy, centres);
    EXPECT_GT(result->reference_changed_count(), 0u);
    // A result's own points (assigned) and none.
    SharedPoints own;
    EXPECT_TRUE(own.empty());
    EXPECT_EQ(own.begin(), own.end());
    own = std::vector<Eigen::Vector3f>{{1, 2, 3}};
    ASSERT_EQ(own.size(), 1u);
    EXPECT_EQ(own[0], Eigen::Vector3f(1, 2, 3));
}
