#pragma once
// occupancy: change detection against an occupancy map with ray-cast visibility, the pipeline of
// "Reliable Real-time Change Detection and Mapping for 3D LiDARs" (TRADR project, ETH Zurich),
// per scan: Sections III-A to III-E (change mapping over a sortie is change_map.hpp, run by
// `mapdiff sequence`).
//
// Stages, each in its own file and timed on its own:
//   reference map   occupancy_map.hpp: an OctoMap file's leaves (io/octomap_io.hpp), or built
//                   from the reference cloud by ray casting from its sensor pose (PCD VIEWPOINT,
//                   PLY viewpoint), at resolution_m, with OctoMap's log-odds updates; mixed
//                   pixels (core/veil.hpp) of a scan with its sensor pose are left out.
//   ground          ground.hpp (Himmelsbach et al. 2010), switchable (`ground`).
//   raycast         occupancy_visibility.hpp: the occupied map voxels the beams crossed, and the
//                   scan points lying in space the reference observed.
//   appearing       occupancy_distance.hpp: D^2 (equation 1, Algorithm 2) from each observed,
//                   non-ground scan point to the nearest occupied map voxel centres; candidates
//                   that are mixed pixels (core/veil.hpp) are set aside (`veiled` field).
//   disappearing    D^2 from each crossed occupied voxel centre to the nearest scan points.
//   clustering      occupancy_clusters.hpp: the candidates (D^2 > threshold) of each direction
//                   grouped by HDBSCAN, with per-cluster features (occupancy_features.hpp).
//   classification  each cluster static or dynamic: the threshold rules T_min / T_max / T_med
//                   (default T_med) or the random forest (occupancy_forest.hpp).
// A scan point is new, and a crossed voxel gone, when D^2 > threshold and (with `clusters` on)
// it belongs to a dynamic cluster. Unobserved space means no change (Algorithm 1): such points
// and voxels score 0, and so do hits (zero_inside_voxels: a point inside an occupied map voxel,
// a voxel holding a point). The score stays D^2 either way. Clusters, static ones included, are in
// ChangeResult::clusters; the scan side gets a `cluster` field (the cluster's index, -1 none).
//
// Where the scan was taken from: its sensor pose (set by `detect --scan-pose` for a scan in its
// sensor frame: see detect_with_model), else the origin of the frame it is given in.
//
// Ground points (the paper removes them from the reading) are never reported new here, but their
// beams still count as observations and they stay neighbours on the disappearing side: they saw
// the floor and the free space above it, and dropping them would make every floor voxel a beam
// grazes look gone.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/voxel.hpp"
#include "mapdiff/methods/occupancy_distance.hpp"
#include "mapdiff/methods/occupancy_forest.hpp"
#include "mapdiff/methods/occupancy_map.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::occupancy {

struct Config {
    double resolution_m = 0.075;  // map voxel edge when built from a cloud (a .bt keeps its own)
    // "x y z" (world frame, m): where a reference cloud without a sensor pose was scanned from.
    std::string reference_origin;
    double sigma_range_m = 0.05;
    // 1 deg: beam spread plus the heading error of localisation (0.5 deg in the simulator's
    // default); on the simulated office 0.5 deg gives precision 0.83, 1 deg 0.95 (README).
    double sigma_azimuth_deg = 1.0;
    double sigma_elevation_deg = 1.0;
    double threshold = 16.0;  // on D^2 (squared Mahalanobis distance, 3 dof)
    int k = 4;                // nearest neighbours searched for Algorithm 2
    bool voxel_correction = true;
    // Algorithm 2 takes off the distance from a voxel's centre to its boundary, so that what
    // lies inside an occupied voxel is at distance 0; its p_corr only approximates the voxel's
    // extent in spherical coordinates (and the k nearest may miss the voxel), which leaves
    // small values there. With this on, an observed scan point inside an occupied map voxel, and
    // a crossed map voxel that holds an observed scan point, score exactly 0 without a search:
    // on bench_occupancy's goal case that is 91 % of the appearing and 43 % of the disappearing
    // queries, whose searched D^2 was at most 0.17 (threshold 16) (docs/benchmarks.md).
    bool zero_inside_voxels = true;
    double max_range_m = 0.0;  // beams followed this far (0: all the way)
    // Returns closer to their sensor than this are the robot itself (its body, mount or arms),
    // not the scene: no beam, not in the map, never a change (0: all but the no-returns at the
    // sensor itself, core/veil.hpp). The real
    // room pair's tilting scanner sees its own platform in 20 % of each scan, all within 0.5 m
    // (docs/real-data.md); where that lies depends on the platform, so there is no default.
    double min_range_m = 0.0;
    bool ground = true;
    double ground_max_slope = 0.15;
    double ground_max_distance_m = 0.1;
    double ground_sensor_height_m = 0.0;  // 0: estimated from the scan
    bool removed = true;
    // Disappearing (ours, occupancy_beams.hpp): an occupied voxel of a map built here from
    // reference scans is never reported gone when fewer than this fraction of the reference beams
    // that reached it ended in it (a thin or edge surface in a corner of its voxel, a stray
    // return in free space): a sortie's beam through it is no news. 0: every crossed voxel, the
    // paper's rule. Chosen on the plant's training seeds (docs/reproduction.md, Plant).
    double min_hit_fraction = 0.0;
    // Mixed pixels (core/veil.hpp): those of reference scans (each with its sensor pose)
    // are left out of the map, and appearing candidates that are mixed pixels are not changes.
    // Neighbours within 1 deg, a few steps of the LiDARs mapdiff simulates (UTM-30LX 0.25 deg,
    // HDL-64E 0.09 deg azimuth and 0.4 deg rings). 20 deg rather than ScanShadowsFilter's usual
    // 10: on the plant's training sortie (seed 1) false confirmed changes fall 547 (off) -> 43
    // (10 deg) -> 16 (15) -> 11 (20), then level off (16 at 25, 10 at 30), while the surface
    // points set aside grow (docs/reproduction.md, Plant).
    bool veil_filter = true;
    double veil_neighbour_deg = 1.0;
    double veil_angle_deg = 20.0;
    int veil_neighbours = 8;
    // Sections III-D and III-E (occupancy_clusters.hpp). min_cluster_size 5: a 20 cm object at
    // 10 m gives a UTM-30LX a few dozen points, its face a handful of 7.5 cm voxels. The rules'
    // threshold is not tuned. On plant the forest maps objects far better than the rules
    // (docs/reproduction.md), but the shipped model was trained with plant's 0.25 deg angular
    // noise (the model records it, and refuses other values), so it is not the default.
    bool clusters = true;
    int min_cluster_size = 5;           // HDBSCAN m_clSize: smaller groups of candidates are noise
    int min_samples = 0;                // HDBSCAN m_pts (0: min_cluster_size)
    std::string classifier = "median";  // none, min, max, median, forest
    double classify_threshold = 64.0;   // D^2_classify of the threshold rules
    std::string forest_model;           // XGBoost model file ("": the model shipped in models/)
};

class BeamIndex;  // occupancy_visibility.hpp

struct Model {
    OccupancyMap map;
    VoxelMap<std::uint8_t> occupied{0.075};  // numbering of the occupied voxels
    // What the ray casting reads of the map, built with the numbering (the map does not change
    // after).
    std::shared_ptr<const BeamIndex> beams;
    // Their centres, in that order; shared with every result (ChangeResult::reference_points).
    std::shared_ptr<const std::vector<Eigen::Vector3f>> centres =
        std::make_shared<const std::vector<Eigen::Vector3f>>();
    // Their runs by map block with the runs' boxes (runs_by_block), for the appearing stage's
    // culling.
    std::vector<SetGroup> centre_groups;
    bool from_octomap = false;
    // Per occupied voxel (centres order): 1 where it is see-through (min_hit_fraction); empty
    // when the test is off or the map has no beams (an OctoMap file).
    std::vector<std::uint8_t> see_through;
    std::shared_ptr<const Forest> forest;  // loaded when classifier = forest
};

// The forest model file a config names: forest_model, else the shipped default.
std::filesystem::path forest_model_path(const Config& config);

// The settings a cluster's features depend on (its distances, candidates and members), as
// "key=value" words in describe()'s formatting, from a detector's parameters: `mapdiff train`
// records them in the forest it saves, and a forest used with other values is an error.
std::string feature_settings(std::span<const ParamInfo> parameters);
// Empty when the forest was trained with these settings (or is an older file that does not
// say), else "forest model FILE: trained with ... (now ...)".
std::string forest_settings_differ(const Forest& forest,
                                   const std::string& name,
                                   const std::string& settings);

const std::vector<Param<Config>>& params();
std::string validate(const Config& config);
Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx);
// The map from several reference scans, each cast from its own sensor_pose (all scans in one
// frame and origin), as OctoMap inserts a sortie scan by scan. An error names a scan without a
// sensor pose or with another origin.
Expected<Model> build_scans(std::span<const PointCloud> scans,
                            const Config& config,
                            const RunContext& ctx);
Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx);

}  // namespace mapdiff::occupancy
