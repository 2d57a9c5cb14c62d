#pragma once
// Range sensors as ray patterns plus a noise model: terrestrial laser scanner stations, spinning
// multi-beam LiDARs with their beam tables, 2D line scanners swept into 3D, a time-of-flight
// RGB-D camera (Kinect v2) and a stereo camera. A scan is one ray per pattern entry, cast from
// the true sensor pose, with noise, dropouts and edge effects applied per ray from a generator
// seeded by (seed, ray index): deterministic and independent of the thread count.
//
// Frames: laser sensors x forward, y left, z up; cameras the optical frame (x right, y down,
// z forward). Scans come back in the sensor frame.

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/sim/raycast.hpp"

namespace mapdiff::sim {

// What happens where neighbouring returns differ by more than edge_jump_m.
enum class EdgeEffect {
    Mixed,     // the beam straddles both surfaces: a range in between (laser and ToF mixed pixels)
    Fattening  // stereo matching smears the nearer surface over the farther one
};

struct RangeNoiseConfig {
    double min_range_m = 0.1;
    double max_range_m = 100.0;
    // Standard deviation of the range (or of the depth when noise_on_depth):
    // sigma_m + sigma_per_m2 * r^2, r the range (or depth) in metres.
    double sigma_m = 0.01;
    double sigma_per_m2 = 0.0;
    bool noise_on_depth = false;       // cameras: the error is along the optical axis
    double dropout_probability = 0.0;  // returns lost at random
    double max_incidence_deg = 90.0;   // returns lost beyond this angle to the surface normal
    double edge_jump_m = 0.0;          // 0: no edge effects
    double edge_probability = 0.0;     // chance that a pixel at an edge is affected
    EdgeEffect edge_effect = EdgeEffect::Mixed;
    // true: only a step in depth is an edge; a neighbour on the plane of this return (the same
    // surface, however grazing: the rings of a spinning LiDAR on a road) is not. false: any range
    // difference beyond edge_jump_m is (the older model, kept for hall, road and office).
    bool edge_needs_step = false;
    // Organized sensors: 1 draws the noise independently per pixel. W > 1 (odd) makes it the
    // per-pixel draws averaged over the W x W window around each pixel, rescaled to the same
    // sigma: a block-matching stereo camera estimates each disparity from a window of pixels, so
    // neighbouring errors share most of their window and a surface comes out smooth and offset
    // rather than rough pixel by pixel. Correlation at pixel offset (dx, dy), inside the image:
    // (1 - |dx| / W) (1 - |dy| / W), zero from W on.
    int noise_window_px = 1;
};

double range_sigma_m(const RangeNoiseConfig& noise, double range_or_depth_m);

struct Sensor {
    std::string name;
    std::vector<Eigen::Vector3f> directions;  // unit vectors, sensor frame, row-major
    std::uint32_t width = 0, height = 0;      // directions.size() == width * height
    RangeNoiseConfig noise;
    bool organized = false;  // keep every ray (NaN where nothing came back), as cameras do
    // Stereo: a point is only measured when the second camera, at this offset in the sensor
    // frame, sees it too.
    std::optional<Eigen::Vector3f> stereo_partner_m;
};

// ---- terrestrial laser scanner --------------------------------------------------------------
// Defaults: a FARO Focus3D class phase-shift scanner (ranging error about 2 mm, 0.6 to 120 m),
// at a coarser angular step than its full resolution (about 0.009 deg) to keep maps tractable.
struct TlsConfig {
    double horizontal_step_deg = 0.3;
    double vertical_step_deg = 0.3;
    double vertical_min_deg = -60.0;  // below: the tripod
    double vertical_max_deg = 90.0;
    RangeNoiseConfig noise{0.6, 120.0, 0.002, 0.0, false, 0.001, 88.0, 0.05, 0.05};
};
Sensor make_tls(const TlsConfig& config);

// ---- spinning multi-beam LiDAR --------------------------------------------------------------
enum class LidarModel { Vlp16, Hdl32e, Hdl64e, Os1_128 };
Expected<LidarModel> lidar_model_from_name(std::string_view name);  // vlp16 hdl32e hdl64e os1-128
std::string_view lidar_model_name(LidarModel model);
// Beam elevations in degrees, from the data sheets: VLP-16 -15..+15 every 2; HDL-32E
// -30.67..+10.67 every 1.33; HDL-64E an upper block of 32 beams from +2 to -8.33 (1/3 deg) and a
// lower block of 32 from -8.83 to -24.83 (about 1/2 deg), the S2 layout (unit calibrations differ
// by tenths of a degree); OS1-128 128 beams uniform over +-22.5.
std::vector<double> beam_elevations_deg(LidarModel model);
// Firings per beam per second; with the spin rate they give the azimuth step.
double firing_rate_hz(LidarModel model);

struct SpinningLidarConfig {
    LidarModel model = LidarModel::Vlp16;
    double rpm = 600.0;
    RangeNoiseConfig noise;
};
// The model's range limits and noise from its data sheet.
SpinningLidarConfig spinning_lidar(LidarModel model);
Sensor make_spinning_lidar(const SpinningLidarConfig& config);

// ---- 2D line scanner swept into 3D -------------------------------------------------------
enum class SweepMode {
    Tilt,    // horizontal scan plane nodding about the y axis (pan-tilt unit)
    Rotate,  // vertical scan plane (containing x and z) turning about the z axis
    // Vertical scan plane turning about z with the scanner's blind sector pointing down (beam
    // angles measured from the zenith): a 270 deg scanner turned half a turn covers the sphere
    // but a cone below it, as a rotating 2D LiDAR on a robot does.
    Spin
};

struct LineScannerConfig {
    std::string model = "lms200";
    double fov_deg = 180.0;
    double step_deg = 0.5;
    double scan_rate_hz = 37.5;  // scan lines per second
    SweepMode sweep = SweepMode::Tilt;
    double sweep_min_deg = -30.0;
    double sweep_max_deg = 30.0;
    double sweep_period_s = 3.0;  // one 3D scan
    RangeNoiseConfig noise;
};
// SICK LMS-200: 180 deg, 0.5 deg (37.5 lines/s; 1 deg gives 75), 80 m, about 1 cm noise.
LineScannerConfig lms200();
// Hokuyo UTM-30LX: 270 deg, 0.25 deg, 40 lines/s, 0.1 to 30 m, about 1 cm noise; known for its
// mixed pixels at edges.
LineScannerConfig utm30lx();
Sensor make_line_scanner(const LineScannerConfig& config);

// ---- cameras ------------------------------------------------------------------------------
// Kinect v2 (time of flight): 512 x 424, 70.6 x 60 deg, 0.5 to 4.5 m, depth sigma
// 1.5 mm + 0.5 mm/m^2 * z^2 (about 1.2 cm at 4.5 m), flying pixels at depth edges, no return
// at grazing incidence.
struct DepthCameraConfig {
    int width = 512;
    int height = 424;
    double horizontal_fov_deg = 70.6;
    double vertical_fov_deg = 60.0;
    RangeNoiseConfig noise{0.5, 4.5, 0.0015, 0.0005, true, 0.005, 80.0, 0.05, 0.5};
};
Sensor make_depth_camera(const DepthCameraConfig& config);

// Stereo pair: depth from disparity d = f b / z, so a disparity error sigma_d gives a depth
// error sigma_z = z^2 sigma_d / (f b); points hidden from the right camera get no depth; edges
// fatten. The maximum range is where the disparity falls to min_disparity_px (or max_range_m,
// a pipeline's depth cap, if nearer). The disparity error can be correlated over the matching
// window (match_window_px, RangeNoiseConfig::noise_window_px); independent by default.
struct StereoCameraConfig {
    int width = 320;
    int height = 240;
    double horizontal_fov_deg = 66.0;
    double baseline_m = 0.12;
    double disparity_sigma_px = 0.1;
    double min_disparity_px = 2.0;
    double max_range_m = 20.0;
    double dropout_probability = 0.02;
    double max_incidence_deg = 80.0;
    double edge_jump_m = 0.1;
    double edge_probability = 0.5;
    // The block matcher's window the disparity noise is correlated over (1: independent per
    // pixel, the default). 9 px at 320 x 240 would be OpenCV StereoBM's default 21 px block at
    // 640 x 480, halved with the image; on the road it changes Table V little (docs).
    int match_window_px = 1;
};
double stereo_focal_px(const StereoCameraConfig& config);
Sensor make_stereo_camera(const StereoCameraConfig& config);

// ---- scanning ---------------------------------------------------------------------------------
// One scan from `pose` (sensor -> world). Points in the sensor frame with an int32 `object_id`
// field (-1 where nothing came back) and, when the scene has ground bodies, a uint8 `ground`
// field (1 on a ground body's surface seen from above, see Hit::ground), and where the sensor has
// edge effects a uint8 `edge` field (1 where one moved the return: a mixed or fattened pixel,
// the truth for mixed-pixel filters). Organized sensors keep
// every ray (NaN for no return); the others keep returns only, in ray order.
PointCloud simulate_scan(const RayCaster& caster,
                         const Sensor& sensor,
                         const Eigen::Isometry3d& pose,
                         std::uint64_t seed,
                         int threads);

// A scan taken on the move and not de-skewed, as a swept 2D scanner assembles it (rows are then
// scan lines in time order): row r is cast from the pose a fraction r / (height - 1) of the way
// from `start` to `end` (linear in position, slerp in rotation), and its points are kept in the
// sensor frame of that moment, so the cloud, read in the `start` frame, is distorted by the motion.
// Labels stay exact.
PointCloud simulate_moving_scan(const RayCaster& caster,
                                const Sensor& sensor,
                                const Eigen::Isometry3d& start,
                                const Eigen::Isometry3d& end,
                                std::uint64_t seed,
                                int threads);

}  // namespace mapdiff::sim
