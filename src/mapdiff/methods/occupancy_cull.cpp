#include "mapdiff/methods/occupancy_cull.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "mapdiff/methods/occupancy_atan.hpp"
#include "mapdiff/methods/occupancy_map.hpp"

namespace mapdiff::occupancy {

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDiffSlack = 1e-6;    // relative, on p - sensor (float rounding: 6e-8)
constexpr double kRangeSlack = 1e-5;   // relative, on the whitened range
constexpr double kAngleSlack = 1e-4;   // rad, on azimuth and elevation (float error: 3e-7)
constexpr double kCosSlack = 1e-6;     // on cos(elevation) (cosf: 6e-8)
constexpr double kArcSlack = 1e-5;     // relative, on the whitened arc, plus kArcAbsolute
constexpr double kArcAbsolute = 1e-4;  // whitened units
constexpr double kSeamSlack = 1e-3;    // rad, on the seam copies' test

// The interval of |x| over [lo, hi].
void abs_range(double lo, double hi, double& near, double& far) {
    near = lo > 0 ? lo : (hi < 0 ? -hi : 0.0);
    far = std::max(std::abs(lo), std::abs(hi));
}

}  // namespace

WhitenedBounds whitened_bounds(const Eigen::Vector3f& lo,
                               const Eigen::Vector3f& hi,
                               const Eigen::Vector3f& sensor,
                               const SphericalNoise& noise,
                               float seam_margin_rad) {
    // The float differences p - sensor lie in [dl, dh].
    double dl[3], dh[3], near[3], far[3];
    for (int a = 0; a < 3; ++a) {
        const double l = static_cast<double>(lo[a]) - sensor[a];
        const double h = static_cast<double>(hi[a]) - sensor[a];
        dl[a] = l - std::abs(l) * kDiffSlack;
        dh[a] = h + std::abs(h) * kDiffSlack;
        abs_range(dl[a], dh[a], near[a], far[a]);
    }
    const double sigma_r = static_cast<float>(noise.sigma_range_m);
    const double sigma_az = static_cast<float>(noise.sigma_azimuth_rad);
    const double sigma_e = static_cast<float>(noise.sigma_elevation_rad);
    WhitenedBounds b;
    const double r_min = std::sqrt(near[0] * near[0] + near[1] * near[1] + near[2] * near[2]);
    const double r_max = std::sqrt(far[0] * far[0] + far[1] * far[1] + far[2] * far[2]);
    b.r_lo = r_min / sigma_r * (1 - kRangeSlack);
    b.r_hi = r_max / sigma_r * (1 + kRangeSlack);
    const double h_min = std::sqrt(near[0] * near[0] + near[1] * near[1]);
    const double h_max = std::sqrt(far[0] * far[0] + far[1] * far[1]);
    // The angles in float (atan2_float of the rounded arguments: within 1e-6 rad of atan2's).
    auto angle = [](double y, double x) {
        return static_cast<double>(atan2_float(static_cast<float>(y), static_cast<float>(x)));
    };
    const double e_min = angle(dl[2], dl[2] >= 0 ? h_max : h_min) - kAngleSlack;
    const double e_max = angle(dh[2], dh[2] >= 0 ? h_min : h_max) + kAngleSlack;
    b.e_lo = e_min / sigma_e;
    b.e_hi = e_max / sigma_e;
    if (!(h_min > 0)) return b;  // the sensor's vertical crosses the box: any azimuth
    // Azimuth: a rectangle that does not hold the sensor and does not meet the seam's ray
    // (y = 0, x < 0) has its azimuths in one piece of (-pi, pi], its extremes at corners.
    if (dl[1] <= 0 && dh[1] >= 0 && dl[0] < 0) return b;  // meets the seam: any azimuth
    const auto xl = static_cast<float>(dl[0]), xh = static_cast<float>(dh[0]);
    const auto yl = static_cast<float>(dl[1]), yh = static_cast<float>(dh[1]);
    const Float4 corner = atan2_float4(Float4{yl, yh, yl, yh}, Float4{xl, xl, xh, xh});
    double a_lo = corner[0], a_hi = corner[0];
    for (int c = 1; c < 4; ++c) {
        a_lo = std::min(a_lo, static_cast<double>(corner[c]));
        a_hi = std::max(a_hi, static_cast<double>(corner[c]));
    }
    a_lo -= kAngleSlack;
    a_hi += kAngleSlack;
    // cos(elevation) over the elevation interval (cos falls with |e|).
    double e_near, e_far;
    abs_range(e_min, e_max, e_near, e_far);
    const double c_hi = std::cos(std::min(e_near, kPi)) + kCosSlack;
    const double c_lo = std::cos(std::min(e_far, kPi)) - kCosSlack;
    auto add_arc = [&](double from, double to) {
        const double p[4] = {from * c_lo, from * c_hi, to * c_lo, to * c_hi};
        const double u0 = *std::min_element(p, p + 4) / sigma_az;
        const double u1 = *std::max_element(p, p + 4) / sigma_az;
        b.u_lo[b.arcs] = u0 - std::abs(u0) * kArcSlack - kArcAbsolute;
        b.u_hi[b.arcs] = u1 + std::abs(u1) * kArcSlack + kArcAbsolute;
        ++b.arcs;
    };
    add_arc(a_lo, a_hi);
    const double seam = static_cast<double>(seam_margin_rad) + kSeamSlack;
    if (a_hi > kPi - seam) add_arc(a_lo - 2 * kPi, a_hi - 2 * kPi);
    if (a_lo < -kPi + seam) add_arc(a_lo + 2 * kPi, a_hi + 2 * kPi);
    return b;
}

std::vector<SetGroup> runs_by_block(std::span<const VoxelKey> keys,
                                    std::span<const Eigen::Vector3f> centres) {
    std::vector<SetGroup> out;
    for (std::size_t i = 0; i < keys.size(); ++i) {
        const VoxelKey block = OccupancyMap::block_of(keys[i]);
        if (out.empty() || !(OccupancyMap::block_of(keys[out.back().begin]) == block))
            out.push_back({static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(i), centres[i],
                           centres[i]});
        SetGroup& g = out.back();
        g.end = static_cast<std::uint32_t>(i + 1);
        g.lo = g.lo.cwiseMin(centres[i]);
        g.hi = g.hi.cwiseMax(centres[i]);
    }
    return out;
}

QueryCells::QueryCells(std::span<const Eigen::Vector3f> whitened, std::span<const float> need) {
    double lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::numeric_limits<double>::infinity();
        hi[a] = -lo[a];
    }
    double max_need = 0;
    for (std::size_t i = 0; i < whitened.size(); ++i) {
        if (!(need[i] >= 0)) continue;
        ++count_;
        max_need = std::max(max_need, static_cast<double>(need[i]));
        for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], static_cast<double>(whitened[i][a]));
            hi[a] = std::max(hi[a], static_cast<double>(whitened[i][a]));
        }
    }
    if (count_ == 0) return;
    // Cells of the largest need (a group then checks about 4^3 of them), coarser where that
    // would make more than about 4 cells a query.
    const double cap = 4.0 * static_cast<double>(count_) + 4096;
    double volume = 1, scale = 0, longest = 0;
    for (int a = 0; a < 3; ++a) {
        volume *= std::max(hi[a] - lo[a], 1e-3);
        scale = std::max({scale, std::abs(lo[a]), std::abs(hi[a])});
        longest = std::max(longest, hi[a] - lo[a]);
    }
    // At most 257 cells an axis, so flat query sets (one axis of about no extent) stay small.
    cell_ = std::max({max_need, std::cbrt(volume / cap), longest / 256, 1e-3});
    reach_ = max_need;
    slack_ = (scale + cell_) * 1e-9;  // the double arithmetic filing a query in its cell
    std::size_t cells = 1;
    for (int a = 0; a < 3; ++a) {
        lo_[a] = lo[a];
        n_[a] = static_cast<std::int32_t>((hi[a] - lo[a]) / cell_) + 1;
        cells *= static_cast<std::size_t>(n_[a]);
    }
    // Filed by a product with the inverse (within 1e-15 relative of the quotient, far inside
    // slack_; an index one past the last is clamped back into the cell that holds it).
    const double inv_cell = 1 / cell_;
    slot_.assign(cells, -1);  // a plain fill; boxes only for the cells with queries
    for (std::size_t i = 0; i < whitened.size(); ++i) {
        if (!(need[i] >= 0)) continue;
        std::size_t c = 0;
        for (int a = 2; a >= 0; --a) {
            const auto j = static_cast<std::int32_t>(
                std::floor((static_cast<double>(whitened[i][a]) - lo_[a]) * inv_cell));
            c = c * static_cast<std::size_t>(n_[a]) +
                static_cast<std::size_t>(std::clamp(j, 0, n_[a] - 1));
        }
        if (slot_[c] < 0) {
            slot_[c] = static_cast<std::int32_t>(boxes_.size());
            boxes_.emplace_back();
        }
        Cell& cell = boxes_[static_cast<std::size_t>(slot_[c])];
        for (int a = 0; a < 3; ++a) {
            const float v = whitened[i][a];
            cell.lo[a] = cell.need < 0 ? v : std::min(cell.lo[a], v);
            cell.hi[a] = cell.need < 0 ? v : std::max(cell.hi[a], v);
        }
        cell.need = std::max(cell.need, need[i]);
    }
}

bool QueryCells::clear_of(const WhitenedBounds& b) const {
    if (count_ == 0) return true;
    // The cells of axis a within reach_ of [l, h]: a cell below f0 ends at or below
    // l - reach_ - slack_, so its queries lie at or below l - reach_ (above f1 likewise).
    auto window = [&](int a, double l, double h, std::int32_t& j0, std::int32_t& j1) {
        const double f0 = std::floor((l - reach_ - slack_ - lo_[a]) / cell_);
        const double f1 = std::floor((h + reach_ + slack_ - lo_[a]) / cell_);
        j0 = static_cast<std::int32_t>(std::clamp(f0, 0.0, static_cast<double>(n_[a] - 1)));
        j1 = static_cast<std::int32_t>(std::clamp(f1, -1.0, static_cast<double>(n_[a] - 1)));
        return f1 >= 0 && f0 <= n_[a] - 1;
    };
    // The gap between [l, h] and a cell's queries along axis a.
    auto gap = [](const Cell& c, int a, double l, double h) {
        return std::max({0.0, l - static_cast<double>(c.hi[a]), static_cast<double>(c.lo[a]) - h});
    };
    std::int32_t r0, r1, e0, e1;
    if (!window(0, b.r_lo, b.r_hi, r0, r1) || !window(2, b.e_lo, b.e_hi, e0, e1)) return true;
    const int arcs = std::max(b.arcs, 1);
    for (int w = 0; w < arcs; ++w) {
        std::int32_t u0 = 0, u1 = n_[1] - 1;
        if (b.arcs > 0 && !window(1, b.u_lo[w], b.u_hi[w], u0, u1)) continue;
        for (std::int32_t ie = e0; ie <= e1; ++ie)
            for (std::int32_t iu = u0; iu <= u1; ++iu) {
                const std::size_t row =
                    (static_cast<std::size_t>(ie) * static_cast<std::size_t>(n_[1]) +
                     static_cast<std::size_t>(iu)) *
                    static_cast<std::size_t>(n_[0]);
                for (std::int32_t ir = r0; ir <= r1; ++ir) {
                    const std::int32_t slot = slot_[row + static_cast<std::size_t>(ir)];
                    if (slot < 0) continue;
                    const Cell& c = boxes_[static_cast<std::size_t>(slot)];
                    double gu = b.arcs > 0 ? std::numeric_limits<double>::infinity() : 0.0;
                    for (int v = 0; v < b.arcs; ++v)
                        gu = std::min(gu, gap(c, 1, b.u_lo[v], b.u_hi[v]));
                    const double gr = gap(c, 0, b.r_lo, b.r_hi), ge = gap(c, 2, b.e_lo, b.e_hi);
                    const double n = c.need;
                    if (gr * gr + gu * gu + ge * ge < n * n) return false;
                }
            }
    }
    return true;
}

}  // namespace mapdiff::occupancy
