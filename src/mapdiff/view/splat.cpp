#include "mapdiff/view/splat.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace mapdiff::view {

namespace {

constexpr float kMargin = 0.95f;  // fraction of the picture the scene may fill
constexpr float kFovYDeg = 50.0f;

float radians(float deg) {
    return deg * std::numbers::pi_v<float> / 180.0f;
}

// A camera at `eye` looking at `target`, world +z up in the picture.
Eigen::Isometry3f look_at(const Eigen::Vector3f& eye, const Eigen::Vector3f& target) {
    const Eigen::Vector3f back = (eye - target).normalized();  // camera +z
    Eigen::Vector3f up_hint = Eigen::Vector3f::UnitZ();
    if (std::abs(back.dot(up_hint)) > 0.999f) up_hint = Eigen::Vector3f::UnitY();
    const Eigen::Vector3f right = up_hint.cross(back).normalized();
    const Eigen::Vector3f up = back.cross(right);
    Eigen::Matrix3f r;
    r.row(0) = right;
    r.row(1) = up;
    r.row(2) = back;
    Eigen::Isometry3f t = Eigen::Isometry3f::Identity();
    t.linear() = r;
    t.translation() = -(r * eye);
    return t;
}

}  // namespace

View top_down_view(const Eigen::AlignedBox3f& box, int width, int height) {
    View v;
    const Eigen::Vector3f c = box.center();
    // Identity rotation: camera x = world x, camera y = world y, looking down world -z.
    v.world_to_camera.translation() = Eigen::Vector3f(-c.x(), -c.y(), -(box.max().z() + 1.0f));
    const Eigen::Vector3f size = box.sizes().cwiseMax(1e-3f);
    v.scale_px = kMargin * std::min(width / size.x(), height / size.y());
    v.centre_px = {0.5f * width, 0.5f * height};
    return v;
}

View perspective_view(
    const Eigen::AlignedBox3f& box, int width, int height, float azimuth_deg, float elevation_deg) {
    View v;
    v.perspective = true;
    const float a = radians(azimuth_deg), e = radians(elevation_deg);
    const Eigen::Vector3f dir(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
    const float half_fov = 0.5f * radians(kFovYDeg);
    v.scale_px = 0.5f * height / std::tan(half_fov);
    v.centre_px = {0.5f * width, 0.5f * height};
    // The nearest distance at which the box's eight corners are inside the margin: the bounding
    // sphere's distance always works, a box seldom needs it (bisection on the corners).
    const float radius = std::max(0.5f * box.sizes().norm(), 1e-3f);
    const float tan_half = std::tan(half_fov) * std::min(1.0f, float(width) / height);
    float far = radius / std::sin(std::atan(tan_half)) / kMargin, near = 0.0f;
    auto fits = [&](float distance) {
        v.world_to_camera = look_at(box.center() + distance * dir, box.center());
        for (int c = 0; c < 8; ++c) {
            Eigen::Vector2f px;
            float depth;
            if (!project(v, box.corner(static_cast<Eigen::AlignedBox3f::CornerType>(c)), px, depth))
                return false;
            const Eigen::Vector2f off = (px - v.centre_px).cwiseAbs();
            if (off.x() > kMargin * v.centre_px.x() || off.y() > kMargin * v.centre_px.y())
                return false;
        }
        return true;
    };
    for (int i = 0; i < 40; ++i) {
        const float mid = 0.5f * (near + far);
        (fits(mid) ? far : near) = mid;
    }
    v.world_to_camera = look_at(box.center() + far * dir, box.center());
    return v;
}

bool project(const View& view, const Eigen::Vector3f& p, Eigen::Vector2f& pixel, float& depth) {
    const Eigen::Vector3f c = view.world_to_camera * p;
    depth = -c.z();
    if (!std::isfinite(depth) || (view.perspective && depth <= 1e-3f)) return false;
    const float s = view.perspective ? view.scale_px / depth : view.scale_px;
    pixel = {view.centre_px.x() + s * c.x(), view.centre_px.y() - s * c.y()};
    return std::isfinite(pixel.x()) && std::isfinite(pixel.y());
}

Canvas::Canvas(int width, int height, Rgb background)
    : image(width, height, background),
      depth(std::size_t(width) * height, std::numeric_limits<float>::infinity()) {}

void splat(Canvas& canvas,
           const View& view,
           std::span<const Eigen::Vector3f> points,
           std::span<const Rgb> colours,
           const SplatStyle& style) {
    const int w = canvas.image.width, h = canvas.image.height, r = style.radius_px;
    for (std::size_t i = 0; i < points.size(); ++i) {
        Eigen::Vector2f px;
        float depth;
        if (!project(view, points[i], px, depth)) continue;
        depth -= style.depth_bias_m;
        const int cx = static_cast<int>(std::floor(px.x())),
                  cy = static_cast<int>(std::floor(px.y()));
        if (cx + r < 0 || cy + r < 0 || cx - r >= w || cy - r >= h) continue;
        const Rgb colour = colours.size() == 1 ? colours[0] : colours[i];
        for (int y = std::max(0, cy - r); y <= std::min(h - 1, cy + r); ++y)
            for (int x = std::max(0, cx - r); x <= std::min(w - 1, cx + r); ++x) {
                float& d = canvas.depth[std::size_t(y) * w + x];
                if (depth >= d) continue;
                d = depth;
                canvas.image.set(x, y, colour);
            }
    }
}

Eigen::AlignedBox3f robust_bounds(std::span<const Eigen::Vector3f> points, double trim) {
    Eigen::AlignedBox3f box;  // empty
    std::vector<float> axis;
    axis.reserve(points.size());
    for (int k = 0; k < 3; ++k) {
        axis.clear();
        for (const auto& p : points)
            if (p.allFinite()) axis.push_back(p[k]);
        if (axis.empty()) return Eigen::AlignedBox3f();
        const auto lo = static_cast<std::size_t>(trim * (axis.size() - 1));
        const std::size_t hi = axis.size() - 1 - lo;
        std::nth_element(axis.begin(), axis.begin() + lo, axis.end());
        const float min = axis[lo];
        std::nth_element(axis.begin(), axis.begin() + hi, axis.end());
        box.min()[k] = min;
        box.max()[k] = axis[hi];
    }
    return box;
}

}  // namespace mapdiff::view
