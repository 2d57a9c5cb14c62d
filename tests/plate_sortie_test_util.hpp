#pragma once
// Shared by test_cli_sequence.cpp and ros/tests/test_ros_node.cpp: a sortie on which presence
// tracking (`sequence --seen-in-place`) decides what is mapped. The reference is the wall and
// plate of wall_plate_test_util.hpp; scan 0 still sees the plate in place, scans 1 to 3 see it
// gone, all from the origin. Without presence the plate's disappearing cluster, seen gone by
// three scans, is confirmed at scan 3 (n_overlap 2); with a presence limit below 1 it is not
// mapped at all, since scan 0 saw its voxels in place.

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "mapdiff/io/cloud_io.hpp"
#include "wall_plate_test_util.hpp"

namespace mapdiff::test {

// The settings that make the plate a cluster of its own: no ground or veil filter (the scene is
// a synthetic grid), every cluster kept (no classifier), the reference seen from the origin.
inline const char* const kPlateSettings[][2] = {
    {"reference_origin", "0 0 0"}, {"ground", "false"},           {"veil_filter", "false"},
    {"classifier", "none"},        {"sigma_azimuth_deg", "0.25"}, {"sigma_elevation_deg", "0.25"}};

// Writes ref.ply, scans/s0.ply..s3.ply and poses.txt (identity) under `dir`; the scans in order.
inline std::vector<PointCloud> write_plate_sortie(const std::filesystem::path& dir) {
    const auto [with_plate, without] = wall_and_plate();
    std::filesystem::create_directories(dir / "scans");
    EXPECT_TRUE(io::write_cloud(dir / "ref.ply", with_plate).ok());
    std::vector<PointCloud> scans{with_plate, without, without, without};
    std::string poses;
    for (std::size_t k = 0; k < scans.size(); ++k) {
        EXPECT_TRUE(
            io::write_cloud(
                dir / "scans" / std::string("s").append(std::to_string(k)).append(".ply"), scans[k])
                .ok());
        poses.append(std::to_string(k)).append(" 0 0 0 0 0 0 1\n");
    }
    std::ofstream(dir / "poses.txt") << poses;
    return scans;
}

// `mapdiff sequence` arguments for that sortie (output in dir/out), presence limit given.
inline std::string plate_sequence_args(const std::filesystem::path& dir, const std::string& seen) {
    std::string a = "sequence --method occupancy --reference " + (dir / "ref.ply").string() +
                    " --scans " + (dir / "scans").string() + " --poses " +
                    (dir / "poses.txt").string() + " --output " + (dir / "out").string() +
                    " --seen-in-place " + seen;
    for (const auto& kv : kPlateSettings)
        a.append(" --set '").append(kv[0]).append("=").append(kv[1]).append("'");
    return a;
}

}  // namespace mapdiff::test
