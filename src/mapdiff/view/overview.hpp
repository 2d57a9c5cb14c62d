#pragma once
// The picture `mapdiff render` writes: a top-down view (left) and a perspective view (right) of
// the same layers, side by side.

#include <Eigen/Core>
#include <span>

#include "mapdiff/view/image.hpp"
#include "mapdiff/view/splat.hpp"

namespace mapdiff::view {

struct OverviewLayer {
    std::span<const Eigen::Vector3f> points;
    Rgb colour;
    // Scales the colour from 55 % (lowest point) to 100 % (highest) so that flat grey structure
    // keeps its shape; the hue is kept (r = g = b stays grey).
    bool shade_by_height = false;
    SplatStyle style;
};

struct OverviewConfig {
    int panel_width_px = 800;
    int panel_height_px = 600;
    Rgb background{24, 26, 31};
    float azimuth_deg = -60.0f;
    float elevation_deg = 35.0f;
};

// Layers drawn in order; both panels frame the robust bounds of every layer's points. An image of
// background only when there are no finite points.
Image render_overview(std::span<const OverviewLayer> layers, const OverviewConfig& cfg = {});

}  // namespace mapdiff::view
