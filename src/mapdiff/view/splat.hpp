#pragma once
// A small point splatter for quick looks (mapdiff render): each point a filled square of a few
// pixels, the nearest point winning per pixel (a z-buffer). Written here rather than taken from a
// library because the job is a few dozen lines and an offscreen OpenGL or VTK stack is not.

#include <Eigen/Geometry>
#include <span>
#include <vector>

#include "mapdiff/view/image.hpp"

namespace mapdiff::view {

// Camera: x to the right, y up, looking along -z (OpenGL's convention).
struct View {
    Eigen::Isometry3f world_to_camera = Eigen::Isometry3f::Identity();
    bool perspective = false;
    // Perspective: pixels per unit of x / depth (the focal length in pixels). Orthographic:
    // pixels per metre.
    float scale_px = 1.0f;
    Eigen::Vector2f centre_px = Eigen::Vector2f::Zero();  // where the optical axis lands
};

// Straight down onto the xy plane (x right, y up in the picture), the box's footprint fitted in
// width x height pixels with a small margin.
View top_down_view(const Eigen::AlignedBox3f& box, int width, int height);
// From above one corner, looking at the box's centre: azimuth around +z from +x, elevation above
// the xy plane, 50 degree vertical field of view, as near as the box's corners allow.
View perspective_view(const Eigen::AlignedBox3f& box,
                      int width,
                      int height,
                      float azimuth_deg = -60.0f,
                      float elevation_deg = 35.0f);

// Pixel (x right, y down) and depth (metres along the view direction) of a point; false when the
// point is behind the camera (perspective) or not finite.
bool project(const View& view, const Eigen::Vector3f& p, Eigen::Vector2f& pixel, float& depth);

// A picture with its depth buffer.
struct Canvas {
    Image image;
    std::vector<float> depth;  // +inf where nothing was drawn
    Canvas(int width, int height, Rgb background);
};

struct SplatStyle {
    int radius_px = 1;          // squares of 2 r + 1 pixels
    float depth_bias_m = 0.0f;  // drawn as if this much nearer: changed points win over grey ties
};

// Draws each point in its colour (colours.size() == points.size(), or one colour for all).
void splat(Canvas& canvas,
           const View& view,
           std::span<const Eigen::Vector3f> points,
           std::span<const Rgb> colours,
           const SplatStyle& style);

// The box holding all but the `trim` fraction of finite points at each end of each axis (far
// outliers would shrink the scene to a dot); an empty box when no point is finite.
Eigen::AlignedBox3f robust_bounds(std::span<const Eigen::Vector3f> points, double trim = 0.001);

}  // namespace mapdiff::view
