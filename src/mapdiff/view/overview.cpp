#include "mapdiff/view/overview.hpp"

#include <algorithm>
#include <vector>

namespace mapdiff::view {

namespace {

Eigen::AlignedBox3f scene_bounds(std::span<const OverviewLayer> layers) {
    std::vector<Eigen::Vector3f> all;
    for (const auto& l : layers) all.insert(all.end(), l.points.begin(), l.points.end());
    return robust_bounds(all);
}

std::vector<Rgb> height_shades(const OverviewLayer& layer, const Eigen::AlignedBox3f& box) {
    std::vector<Rgb> out(layer.points.size());
    const float z0 = box.min().z(), dz = std::max(box.sizes().z(), 1e-3f);
    for (std::size_t i = 0; i < out.size(); ++i) {
        const float t = std::clamp((layer.points[i].z() - z0) / dz, 0.0f, 1.0f);
        const float f = 0.55f + 0.45f * t;
        out[i] = {static_cast<std::uint8_t>(layer.colour.r * f),
                  static_cast<std::uint8_t>(layer.colour.g * f),
                  static_cast<std::uint8_t>(layer.colour.b * f)};
    }
    return out;
}

Image draw(std::span<const OverviewLayer> layers,
           const View& view,
           const Eigen::AlignedBox3f& box,
           const OverviewConfig& cfg) {
    Canvas canvas(cfg.panel_width_px, cfg.panel_height_px, cfg.background);
    for (const auto& layer : layers) {
        if (layer.shade_by_height) {
            const std::vector<Rgb> shades = height_shades(layer, box);
            splat(canvas, view, layer.points, shades, layer.style);
        } else {
            splat(canvas, view, layer.points, std::span<const Rgb>(&layer.colour, 1), layer.style);
        }
    }
    return std::move(canvas.image);
}

}  // namespace

Image render_overview(std::span<const OverviewLayer> layers, const OverviewConfig& cfg) {
    const int w = cfg.panel_width_px, h = cfg.panel_height_px;
    Image out(2 * w, h, cfg.background);
    const Eigen::AlignedBox3f box = scene_bounds(layers);
    if (box.isEmpty()) return out;
    paste(out, draw(layers, top_down_view(box, w, h), box, cfg), 0, 0);
    paste(out,
          draw(layers, perspective_view(box, w, h, cfg.azimuth_deg, cfg.elevation_deg), box, cfg),
          w, 0);
    return out;
}

}  // namespace mapdiff::view
