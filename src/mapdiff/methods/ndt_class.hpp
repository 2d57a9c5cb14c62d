#pragma once
// ndt-class: change detection by ND-voxel classification (Katsura et al. 2019, Section IV), in
// three stages that can each be switched off to rerun the paper's ablation (Tables III and V).
//
// 1. Classification (IV-A). With the cell's covariance eigenvalues l1 <= l2 <= l3 (as measured,
//    not regularised), eqs. (1)-(3) read "line: l3 >> l2 ~ l1", "sheet: l3 ~ l2 >> l1", "sphere:
//    all comparable". We make ">>" a ratio test:
//        line    if l2 < line_ratio * l3          (default 0.1)
//        sheet   else if l1 < sheet_ratio * l2    (default 0.1)
//        sphere  otherwise;
//    a voxel with no points is empty. A voxel with 1 to min_points - 1 points has no reliable
//    shape: a scan voxel like that is not judged; on the map side it counts as empty.
//    Two voxels match when their classes agree and, for sheets, |n_map . n_scan| >= Nt (eq. 4,
//    n the eigenvector of l1) and, for lines, |v_map . v_scan| >= Vt (eq. 5, v the eigenvector
//    of l3). We read the paper's "(n_map, n_measured) < Nt, Nt = 0.5" as the inner product of the
//    unit vectors, taken in absolute value because an eigenvector's sign is arbitrary: the shapes
//    differ when their normals (directions) are more than acos(0.5) = 60 degrees apart.
//    Partial views (our addition, sheet_tolerance_m; 0 gives the paper's test): a scan voxel
//    that sees only a strip or a corner of a map sheet (at the frustum's edge, or beside an
//    occluder) has the shape of a line, or of a noisy sphere, though nothing changed. On the
//    simulated hall three in four of classification's false voxels were such map sheets, while
//    no voxel holding a cube was (docs/reproduction.md). So a scan line or sphere matches a map
//    sheet when its points' spread along the sheet's normal, sqrt(n^T Sigma_scan n), is at most
//    sheet_tolerance_m: it lies flat in the sheet's plane. Like the sheet test, this compares
//    orientation and thickness, not position, so a pose error along the normal does not count.
//    Thick sheets (our addition, sheet_thickness_m; 0 gives the paper's test): a small object
//    on a floor (a 10 cm cube in a 0.4 m voxel) leaves the voxel a sheet with the floor's normal,
//    which the paper's test matches. A scan sheet whose spread along the map sheet's normal
//    exceeds the map sheet's own thickness, sqrt(l1_map), by more than sheet_thickness_m is
//    changed. The spread is the partial-view rule's measure; it also grows with tilt (sigma
//    sin(theta) for a sheet of in-plane sigma tilted by theta: 2 cm at 15 degrees for a full
//    0.4 m voxel), so for large sheets this is a tighter test than Nt's 60 degrees. Relative to
//    the map's thickness, so that a noisy map (a Kinect reference) is not outvoted by its own
//    noise: on the real Kinect pair a fixed 0.02 m bound flagged 8.2 %, the relative one 0.9 %
//    (as without the rule). On the simulated hall comparing the scan's own thickness
//    sqrt(l1_scan) instead found 15 of 20 10 cm cubes, the spread 18 (docs/reproduction.md).
//    Partial views of spheres and lines (our addition, with sheet_tolerance_m): a map voxel
//    holding a step (a kerb: road, kerb face and sidewalk) or clutter is a sphere or a line,
//    and a scan that sees only part of it has another class. Such a scan cell matches the map
//    sphere or line when it lies within the map cell, to the tolerance: its standard deviation
//    along u is at most the map's plus sheet_tolerance_m (a part of a point set spreads no more
//    than the whole), for u each principal direction of Sigma_scan - Sigma_map. A new object
//    beside a step adds spread the map lacks. Scan side only (see the reference side below). On
//    the simulated road, stereo capped at 5.4 m, it cleared every false voxel on the kerbs (33
//    in seed 1) and took the full method from 145 / 139 / 127 to 87 / 87 / 86 flagged voxels,
//    all objects still found (docs/reproduction.md, Road).
//    Range noise (our addition, range_sigma_per_m2; 0: none): a scan point's range error
//    (sigma = k r^2 for a stereo or structured-light camera, k = sigma_disparity / (f b)) adds
//    (k r^2)^2 (d . u)^2 to the scan cell's variance along u, d the unit ray from the sensor to the
//    cell's mean, r its range. The partial-view, containment and thick-sheet tests discount that
//    part of the spread, so that a distant partial view is not flagged for its noise alone.
//    Needs the scan's sensor pose (PointCloud::sensor_pose: mapdiff sequence sets it, mapdiff
//    bench does not); without one the term is left out. Road, capped: 87 -> 57-64 voxels.
// 2. Overlapping (IV-B). The map is built on eight grids offset by half a voxel (ndt_map.hpp); a
//    scan voxel is unchanged when any of the up to 27 map voxels whose centres lie within half a
//    voxel of its centre matches it. Off: only the map voxel on the same grid position.
// 3. Voting (IV-C) over a sequence: each changed voxel of each scan votes into the 27 voxels
//    around it with weight w(p) = exp(-|p - c|^2 / (2 sigma^2)), the normal density N(c, sigma^2)
//    of eq. (6) scaled to 1 at its centre (so a vote counts 1 in its own voxel, 0.135 in a face
//    neighbour at 0.4 m / 0.2 m, 0.018 at an edge, 0.0025 at a corner). A voxel is reported when
//    its accumulated votes reach vote_threshold (default 3: about three sightings;
//    on the simulated hall 2 gave 95.5 % voxel precision, 3 gave 98.7 %, docs/reproduction.md).
//    Voting needs a sequence, so it lives in VoteGrid, owned by the caller (mapdiff sequence);
//    detect() on one scan returns stages 1-2.
//
// Reference side ("gone"): a base-grid map voxel with a shape is observed when the scan has points
// in it or in one of the 26 voxels around it, and gone when the scan's voxel at the same place is
// empty, or has a shape that matches neither it nor any of the 27 overlapped map voxels around it
// (so a change that is only quantisation does not count; the containment rule is left out here,
// since a scan that sees less than the map voxel held is what a removal looks like). A scan
// voxel there with too few points leaves it unjudged. No rays: a map voxel hidden behind a nearer
// scan surface within one voxel is reported gone. Scan voxels are not overlapped (eight scan grids
// would cost eight voxelisations per frame), so this side has no tolerance to pose error beyond the
// voxel itself.

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/methods/ndt_map.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::ndt_class {

struct Config {
    double voxel_size_m = 0.4;  // Katsura et al., Section VI
    int min_points = 6;
    double min_eigen_ratio = 0.01;
    double line_ratio = 0.1;
    double sheet_ratio = 0.1;
    double normal_threshold = 0.5;     // Nt
    double direction_threshold = 0.5;  // Vt
    double sheet_tolerance_m = 0.02;   // partial views of a sheet (our addition; 0: off)
    double sheet_thickness_m = 0.02;   // thick scan sheets on map sheets (our addition; 0: off)
    double range_sigma_per_m2 = 0.0;  // scan range noise sigma = this * r^2 (our addition; 0: none)
    bool overlap = true;
    bool voting = true;  // used by sequences (VoteGrid); one scan has nothing to vote with
    double vote_sigma_m = 0.2;
    double vote_threshold = 3.0;
    bool removed = true;
};

enum class Shape : std::uint8_t { Empty = 0, Sphere = 1, Sheet = 2, Line = 3 };

using Model = ndt::NdtMap;

const std::vector<Param<Config>>& params();
std::string validate(const Config& config);
Expected<Model> build(const PointCloud& reference, const Config& config, const RunContext& ctx);
Expected<ChangeResult> detect(const Model& model,
                              const PointCloud& scan,
                              const Config& config,
                              const RunContext& ctx);

// Stage 1: the class of a cell (Empty below min_points points).
Shape classify(const NdtCell& cell, int min_points, const Config& config);
// a is the scan's cell, b the map's. 0 when a and b match (same class; sheets/lines within the
// angle; a line or sphere lying flat in a map sheet), else 1 - |cos| for sheets and lines of the
// same class, and 1 for different classes.
// `noise` is the scan cell's range-noise vector sigma(r) d (zero: no noise term), whose
// variance (noise . u)^2 along u the tests of a and b's spreads discount.
// sqrt(n^T Sigma n): the cell's standard deviation along the unit vector n, less the noise's part.
double spread_along(const NdtCell& cell,
                    const Eigen::Vector3d& n,
                    const Eigen::Vector3d& noise = Eigen::Vector3d::Zero());
// sqrt(l1): the cell's standard deviation along its thinnest direction.
double thickness(const NdtCell& cell);
// Whether a (less the noise) lies within b to the tolerance: along each principal direction u of
// Sigma_a - noise noise^T - Sigma_b, spread_along(a, u, noise) <= spread_along(b, u) + tolerance.
bool contained_in(const NdtCell& a,
                  const NdtCell& b,
                  double tolerance_m,
                  const Eigen::Vector3d& noise = Eigen::Vector3d::Zero());
float dissimilarity(const NdtCell& a,
                    Shape sa,
                    const NdtCell& b,
                    Shape sb,
                    const Config& config,
                    const Eigen::Vector3d& noise = Eigen::Vector3d::Zero(),
                    bool containment = true);

// Stages 1-2 on one scan, per voxel.
struct VoxelChanges {
    ndt::ScanCells scan;
    std::vector<std::uint8_t> scan_changed;  // per scan voxel
    std::vector<float> scan_score;           // per scan voxel: least dissimilarity, 0 unjudged
    std::vector<std::uint8_t> map_gone;      // per model cell (base-grid cells only)
    std::vector<std::uint8_t> map_observed;
};
Expected<VoxelChanges> compare(const Model& model, const PointCloud& scan, const Config& config);

// Stage 3: votes accumulated over a sequence, in the reference frame, on the base grid.
struct VoteGrid {
    explicit VoteGrid(const Config& config)
        : sigma_m(config.vote_sigma_m), appeared(config.voxel_size_m), gone(config.voxel_size_m) {}
    double sigma_m;
    VoxelMap<float> appeared;  // votes for "new in the scans"
    VoxelMap<float> gone;      // votes for "gone from the reference"
    int scans = 0;
};
// Each changed voxel adds w(p) to the 27 voxels p around it (eq. 6).
void cast_votes(VoxelMap<float>& votes, const std::vector<VoxelKey>& changed, double sigma_m);
void vote(VoteGrid& grid, const Model& model, const VoxelChanges& changes);
// The per-point result of one scan; with votes, a voxel changed in this scan is reported only
// where the accumulated votes reach config.vote_threshold.
ChangeResult to_result(const Model& model,
                       const VoxelChanges& changes,
                       const Config& config,
                       const VoteGrid* votes);

}  // namespace mapdiff::ndt_class
