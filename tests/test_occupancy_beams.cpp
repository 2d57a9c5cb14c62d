// occupancy's see-through test (occupancy_beams.hpp): the reference beams counted per occupied
// voxel against counts known by construction, and the method on a hand-built scene where a
// stray reference return in free space is gone by the paper's rule and not with the test, while
// a removed solid plate is gone either way.

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/occupancy_beams.hpp"
#include "mapdiff/methods/occupancy_map.hpp"
#include "wall_plate_test_util.hpp"

using namespace mapdiff;
using namespace mapdiff::occupancy;

namespace {

std::size_t index(const VoxelMap<std::uint8_t>& occ, const VoxelKey& k) {
    const std::int64_t i = occ.index_of(k);
    EXPECT_GE(i, 0);
    return static_cast<std::size_t>(i);
}

}  // namespace

// 0.1 m voxels, sensor at the centre of voxel (0, 0, 0). Occupied: A = (10, 0, 0) in the corridor
// and the wall voxels (20, 0..2, 0). One beam ends in A; nine end in wall voxel (20, 0, 0) and
// pass through A (their y stays in row 0 there); one ends in (20, 2, 0), crossing row 1 at A's x.
TEST(OccupancyBeams, CountsEndsAndPassesPerOccupiedVoxel) {
    OccupancyMap map(0.1);
    for (const VoxelKey& k :
         {VoxelKey{10, 0, 0}, VoxelKey{20, 0, 0}, VoxelKey{20, 1, 0}, VoxelKey{20, 2, 0}})
        map.set(k, 2.0f);
    VoxelMap<std::uint8_t> occ(0.1);
    for (const VoxelKey& k : map.occupied_keys()) occ.insert(k);
    const Eigen::Vector3f sensor(0.05f, 0.05f, 0.05f);
    std::vector<Eigen::Vector3f> beams{{1.05f, 0.05f, 0.05f}, {2.05f, 0.25f, 0.05f}};
    for (int i = 0; i < 9; ++i) beams.emplace_back(2.05f, 0.01f + 0.01f * float(i), 0.05f);
    const VoxelKey a{10, 0, 0}, w0{20, 0, 0}, w1{20, 1, 0}, w2{20, 2, 0};

    for (int threads : {1, 4}) {
        BeamCounts c = zero_counts(occ.size());
        count_beams(map, occ, beams, sensor, 0.0, threads, c);
        EXPECT_EQ(c.ended[index(occ, a)], 1u) << threads;
        EXPECT_EQ(c.passed[index(occ, a)], 9u) << threads;
        EXPECT_EQ(c.ended[index(occ, w0)], 9u);
        EXPECT_EQ(c.passed[index(occ, w0)], 0u);
        EXPECT_EQ(c.ended[index(occ, w1)] + c.passed[index(occ, w1)], 0u);
        EXPECT_EQ(c.ended[index(occ, w2)], 1u);

        // A: 1 of 10 beams ended there. Not see-through at 0.1 (not fewer), see-through above;
        // the wall never; a voxel no beam reached never.
        const auto at_010 = see_through(c, 0.1), at_011 = see_through(c, 0.11);
        EXPECT_EQ(at_010[index(occ, a)], 0);
        EXPECT_EQ(at_011[index(occ, a)], 1);
        EXPECT_EQ(at_011[index(occ, w0)], 0);
        EXPECT_EQ(see_through(c, 1.0)[index(occ, w1)], 0);
    }
    // Cut at 1.5 m: the nine long beams still pass A but end nowhere; the one into A is whole.
    BeamCounts cut = zero_counts(occ.size());
    count_beams(map, occ, beams, sensor, 1.5, 1, cut);
    EXPECT_EQ(cut.ended[index(occ, a)], 1u);
    EXPECT_EQ(cut.passed[index(occ, a)], 9u);
    EXPECT_EQ(cut.ended[index(occ, w0)], 0u);
}

// A wall at x = 3 m seen from the origin, a plate at x = 2 m in front of part of it, and one
// stray return at (1.5, 0, 0) in free space (a mixed pixel, say; the veil filter is off so that
// it stays). The scan: the same wall, the plate gone, no stray. The paper's rule reports the
// stray voxel gone (the wall beams cross it; the nearest scan point is 1.5 m further in range);
// with min_hit_fraction 0.5 it stays observed and not gone (1 of about 50 beams that reached it
// ended there). The plate's voxels, which ended every reference beam that reached them, are
// gone either way.
TEST(OccupancyBeams, StrayReturnIsNotGoneButARemovedPlateIs) {
    test::WallAndPlate scene = test::wall_and_plate();
    PointCloud& ref = scene.with_plate;
    const PointCloud& scan = scene.without;
    const Eigen::Vector3f stray(1.5f, 0.001f, 0.001f);
    ref.points.push_back(stray);
    ref.width = static_cast<std::uint32_t>(ref.size());

    Config c;
    c.ground = false;
    c.clusters = false;
    c.veil_filter = false;
    c.sigma_azimuth_deg = c.sigma_elevation_deg = 0.25;
    for (double fraction : {0.0, 0.5}) {
        c.min_hit_fraction = fraction;
        auto model = build(ref, c, {});
        ASSERT_TRUE(model.ok()) << model.error().message;
        EXPECT_EQ(model->see_through.empty(), fraction == 0.0);
        auto r = detect(*model, scan, c, {});
        ASSERT_TRUE(r.ok()) << r.error().message;
        const VoxelKey stray_key = model->map.key_of(stray);
        std::size_t plate = 0, plate_gone = 0, other_gone = 0;
        bool stray_seen = false;
        for (std::size_t v = 0; v < r->reference_points.size(); ++v) {
            const Eigen::Vector3f p = r->reference_points[v];
            const bool gone = r->reference_change[v];
            if (model->map.key_of(p) == stray_key) {
                stray_seen = true;
                EXPECT_EQ(r->reference_observed[v], 1);
                EXPECT_EQ(gone, fraction == 0.0) << fraction;
            } else if (std::abs(p.x() - 2.0f) < 0.1f && test::in_plate(p.y(), p.z())) {
                ++plate;
                plate_gone += gone;
            } else {
                other_gone += gone;
            }
        }
        EXPECT_TRUE(stray_seen);
        EXPECT_GT(plate, 10u);
        EXPECT_GE(double(plate_gone), 0.9 * double(plate)) << fraction;
        EXPECT_EQ(other_gone, 0u) << fraction;
    }
}
