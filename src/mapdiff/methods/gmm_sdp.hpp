#pragma once
// gmm-sdp: the reference as a Gaussian mixture found by split-EM with MDL model selection, and
// the spatial difference probability of each scan point against it (Silva Filho, Drews-Jr,
// Botelho, "Detecting Changes in 3D Maps using Gaussian distribution").
//
// Build (the expensive step, once per reference): voxel-grid simplification (voxel_size_m, 0.02 m
// as in the paper; at most max_points points kept, an even stride through the voxel centroids, so
// a million-point map costs what the paper's 80k do), then split-EM (gmm_split_em.hpp: EM of
// gmm_em.hpp, cost of gmm_cost.hpp, split of gmm_split.hpp), over all points at once or, with
// tile_size_m > 0, per column (gmm_tiles.hpp). Detect: p_diff per scan point (gmm_detect.hpp,
// through the index the model keeps), changed above `threshold`.
//
// Reference side, by swapping roles as the paper's conclusion proposes: the scan is modelled the
// same way and every reference point is scored against the scan's mixture. Only reference points
// with a scan point within about observed_radius_m (a coarse grid of that cell size, dilated by
// one cell) are observed; the others are never reported gone. Without rays it cannot tell gone
// from hidden behind something nearer the sensor within that radius. This side costs a second
// split-EM per scan, and needs the reference points, which a model file does not keep.

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/core/view.hpp"
#include "mapdiff/methods/gmm_detect.hpp"
#include "mapdiff/methods/gmm_mixture.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::gmm_sdp {

struct Config {
    // Build: these shape the mixture, and a model file must have been built with the same.
    double voxel_size_m = 0.02;  // pre-processing voxel grid (the paper's value)
    double tile_size_m = 0.0;    // split-EM per square column (gmm_tiles.hpp); 0: one mixture
    int max_points = 100000;     // EM points at most, after the voxel grid
    double min_sigma_m = 0.01;   // standard deviation floor added to every covariance
    int max_components = 64;     // per tile
    int split_attempts = 1;      // components tried per round before split-EM stops (paper: 1)
    // Rank split candidates by points times entropy gap (ours) instead of the gap (the paper's
    // eq. 11, false): the per-point gap splits off tiny components of stray mixed pixels, which
    // then explain new objects in free space (gmm_split.hpp). Ranked by mass eq. 6 rarely stops
    // split-EM before max_components, so the cap sets the mixture's size (docs/reproduction.md,
    // Office: chosen on the training draws; without a cap eq. 6 stops at 67 to 203 components on
    // the office, 234 on the real Velodyne pair, which then flags 3.5 % of a static street).
    bool split_by_mass = true;
    int max_em_iterations = 100;
    double em_tolerance = 1e-3;  // nats per point: EM stops when it gains less
    // Detect.
    double explain_probability = 0.9;  // posterior a component needs to explain a point alone
    std::string probability = "chi2";  // chi2: F_chi2_3(d2) | paper: 1 - exp(-d2 / 2)
    double threshold = 0.999;          // p_diff above this is a change (paper: 0.9)
    bool removed = true;
    double observed_radius_m = 0.5;
    // Mixed pixels (core/veil.hpp; not in the paper): a reference that is one scan (its sensor
    // pose, or reference_origin) is fitted without its mixed pixels, which fill free space with
    // light, wide components that explain new objects there (the office's box behind the table
    // edge); the scan's mixed pixels are not new, nor are the reference's gone. The angle is
    // occupancy's (chosen on the plant). A model file records them when they applied.
    bool veil_filter = true;
    double veil_angle_deg = 20.0;
    // A mixed pixel is a sample of the surface its range lies nearer to (core/veil.hpp,
    // veil_surfaces): with veil_surface it is new (gone) when that surface's point is, so that a
    // new object keeps the mixed pixels of its own edges; without, no mixed pixel is ever a change.
    bool veil_surface = true;
    // The filter's mixed pixels grown by their neighbours (core/veil.hpp, grown_veil: a point
    // most of whose 8 nearest points are mixed pixels) are left out of the fits too; only the
    // filter's own are never changes. Off: what it changes on the office (seed 2's box found,
    // seed 1's lost) is where greedy split-EM stops, which leaving out as many random points
    // changes as much; most points it grows are not mixed pixels (docs/reproduction.md).
    bool veil_grow = false;
    // Field of view (not in the paper): where one cloud's sensor is known, the other cloud's
    // points in directions it has no return in (none within the veil filter's neighbour angle,
    // 1 deg) lie outside what it saw: a scan point there is not new, a reference point there is
    // not observed (core/view.hpp).
    bool field_of_view = true;
    std::string reference_origin;  // "x y z" (world, m): where a one-scan reference was taken
    // Returns closer to their sensor than this (where it is known, as for the veil filter) are
    // the robot itself, not the scene: left out of either mixture and never a change (0: every
    // point counts; occupancy's min_range_m). A model file records it when it applied. Points
    // at the sensor itself (within 1 mm: a driver's 0 0 0 for a beam with no return) are left
    // out so whatever this is.
    double min_range_m = 0.0;
};

struct Model {
    gmm::Mixture mixture;  // relative to origin
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    Config built_with;               // its build settings (the detect ones are not used)
    std::size_t reference_size = 0;  // points in the reference
    std::size_t em_points = 0;       // after the voxel grid and max_points
    std::size_t tiles = 0;           // cubes split-EM ran on (1: one mixture)
    double cost = 0, log_likelihood = 0;
    int em_iterations = 0;
    // Whether the reference's sensor was known, so that built_with's veil_filter, veil_angle_deg
    // and min_range_m shaped the mixture (points left out of the fit).
    bool reference_sensor = false;
    // The reference's points, for the reference side; empty in a model loaded from a file.
    std::vector<Eigen::Vector3f> reference_points;
    // 1 on the reference's mixed pixels; empty when the reference's sensor is not known.
    std::vector<std::uint8_t> reference_veiled;
    // For each mixed pixel, the reference point of the surface it belongs to (-1: none, or not
    // asked for: veil_surface off); empty when reference_veiled is.
    std::vector<std::int64_t> reference_surface;
    // 1 on the reference's points within min_range_m of its sensor or at it (no returns);
    // empty when its sensor is not known.
    std::vector<std::uint8_t> reference_near;
    // The reference's rays from its sensor; null when the sensor is not known.
    std::shared_ptr<const SampledDirections> reference_view;
    // The mixture indexed for scoring at the reach of the threshold it was built or loaded
    // with; detect builds another for a different threshold.
    std::shared_ptr<const gmm::ScoreIndex> index;
};

const std::vector<Param<Config>>& params();
std::string validate(const Config& config);
Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx);
Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx);

// The points split-EM runs on: voxel grid of voxel_size_m, then at most max_points by even stride.
std::vector<Eigen::Vector3f> preprocess(const PointCloud& cloud, const Config& config);

// Empty when `model` was built with the build settings of `config`, else what differs. The
// filters of the reference's points count only where its sensor was known.
std::string build_settings_differ(const Model& model, const Config& config);

// The registry's traits (see MethodDetector in detector.hpp).
struct Method {
    using Config = gmm_sdp::Config;
    using Model = gmm_sdp::Model;
    static constexpr const char* kName = "gmm-sdp";
    static Config defaults() { return {}; }
    static const auto& params() { return gmm_sdp::params(); }
    static std::string validate(const Config& c) { return gmm_sdp::validate(c); }
    static auto build(const PointCloud& r, const Config& c, const RunContext& x) {
        return gmm_sdp::build(r, c, x);
    }
    static auto detect(const Model& m, const PointCloud& s, const Config& c, const RunContext& x) {
        return gmm_sdp::detect(m, s, c, x);
    }
    static Expected<void> save_model(const std::filesystem::path& path, const Model& m);
    static Expected<Model> load_model(const std::filesystem::path& path, const Config& c);
    static Eigen::Vector3d origin(const Model& m) { return m.origin; }
};

}  // namespace mapdiff::gmm_sdp
