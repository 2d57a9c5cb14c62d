#include "mapdiff/methods/ground.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <memory>
#include <numbers>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/occupancy_distance.hpp"  // hypot_float

namespace mapdiff::occupancy {

namespace {

struct Line {
    double m = 0, b = 0;            // z = m r + b
    double r_begin = 0, r_end = 0;  // prototypes' range span
    double at(double r) const { return m * r + b; }
};

// Least-squares line through (r, z) with its RMS error.
struct LineFit {
    double n = 0, sr = 0, sz = 0, srr = 0, srz = 0, szz = 0;
    void add(double r, double z) {
        n += 1;
        sr += r;
        sz += z;
        srr += r * r;
        srz += r * z;
        szz += z * z;
    }
    bool solve(Line& line, double& rmse) const {
        const double det = n * srr - sr * sr;
        if (n < 2 || det <= 1e-12) return false;
        line.m = (n * srz - sr * sz) / det;
        line.b = (sz - line.m * sr) / n;
        // sum (z - m r - b)^2 from the sums.
        const double sse = szz - 2 * line.m * srz - 2 * line.b * sz + line.m * line.m * srr +
                           2 * line.m * line.b * sr + n * line.b * line.b;
        rmse = std::sqrt(std::max(0.0, sse) / n);
        return true;
    }
};

struct Prototype {
    double r, z;
};

// Ground lines of one sector from its prototypes (sorted by range).
std::vector<Line> ground_lines(const std::vector<Prototype>& protos,
                               double ground_z,
                               const GroundConfig& c) {
    std::vector<Line> lines;
    std::size_t i = 0;
    bool have_prev = false;
    Line prev;
    while (i < protos.size()) {
        // A line must connect to the ground: under the sensor or at the previous line's end.
        const Prototype& first = protos[i];
        const double expected = have_prev ? prev.at(first.r) : ground_z;
        const double gate = have_prev ? c.max_step_m : c.max_start_height_m;
        if (std::abs(first.z - expected) > gate) {
            ++i;
            continue;
        }
        LineFit fit;
        fit.add(first.r, first.z);
        Line line;
        line.m = have_prev ? prev.m : 0.0;
        line.b = first.z - line.m * first.r;
        line.r_begin = line.r_end = first.r;
        std::size_t j = i + 1;
        for (; j < protos.size(); ++j) {
            if (std::abs(protos[j].z - line.at(protos[j].r)) > c.max_step_m) break;
            LineFit trial = fit;
            trial.add(protos[j].r, protos[j].z);
            Line candidate;
            double rmse = 0;
            if (trial.solve(candidate, rmse)) {
                if (std::abs(candidate.m) > c.max_slope || rmse > c.max_rmse_m) break;
                candidate.r_begin = line.r_begin;
                line = candidate;
            }
            fit = trial;
            line.r_end = protos[j].r;
        }
        lines.push_back(line);
        prev = line;
        have_prev = true;
        i = j;
    }
    return lines;
}

// The sector of the direction (x, y): Himmelsbach's azimuth segments counted from -pi, by
// atan2 of the two floats (std::atan2 of floats is atan2f) and double arithmetic. This is the
// definition; Sectors below gives the same index without atan2 away from the boundaries.
int sector_by_atan2(float x, float y, int segments) {
    const double a = std::atan2(y, x) + std::numbers::pi;
    const auto s = static_cast<std::int32_t>(a / (2 * std::numbers::pi) * segments);
    return std::clamp(s, 0, segments - 1);
}

// sector_by_atan2 without atan2 for almost every direction: a cheap guess of the angle, then
// the direction's side of the guessed sector's two boundary rays by cross products in double.
// atan2f is off the true angle by about a float ulp (2.4e-7 rad at pi) and the double steps
// after it by far less, so a direction more than kMarginRad inside a sector is in that sector
// by sector_by_atan2 too; nearer a boundary (0.13 % of the goal scan's points at 360 segments),
// at the sensor and for non-finite directions, atan2 decides.
class Sectors {
  public:
    explicit Sectors(int segments) : segments_(segments) {
        if (segments < 3 || segments > (1 << 16)) return;  // wedges of pi and more; or tiny
        per_rad_ = segments / (2 * std::numbers::pi);
        boundary_.resize(static_cast<std::size_t>(segments) + 1);
        for (int k = 0; k <= segments; ++k) {
            const double a = 2 * std::numbers::pi * k / segments - std::numbers::pi;
            boundary_[static_cast<std::size_t>(k)] = {std::cos(a), std::sin(a)};
        }
    }

    int operator()(float fx, float fy) const {
        if (!boundary_.empty()) {
            const double x = fx, y = fy, ax = std::abs(x), ay = std::abs(y), sum = ax + ay;
            // The angle from the x axis in its quadrant is pi/4 + atan(v), v in [-1, 1];
            // atan by Abramowitz and Stegun 4.4.49, within 1e-5 rad. At the sensor and for
            // infinite directions v is NaN, and so is the guess: the checks below then fail.
            const double v = (ay - ax) / sum, v2 = v * v;
            const double in_quadrant =
                std::numbers::pi / 4 +
                v * (0.9998660 +
                     v2 * (-0.3302995 + v2 * (0.1801410 + v2 * (-0.0851330 + v2 * 0.0208351))));
            const double a =
                x < 0 ? (y < 0 ? in_quadrant - std::numbers::pi : std::numbers::pi - in_quadrant)
                      : (y < 0 ? -in_quadrant : in_quadrant);
            const double t = (a + std::numbers::pi) * per_rad_;
            int k = t > 0 ? (t < segments_ ? static_cast<int>(t) : segments_ - 1) : 0;
            // |d| sin(angle) > kMarginRad (|x| + |y|) implies angle > kMarginRad.
            const double margin = kMarginRad * sum;
            for (int tries = 0; tries < 2; ++tries) {
                const Direction& lo = boundary_[static_cast<std::size_t>(k)];
                const Direction& up = boundary_[static_cast<std::size_t>(k) + 1];
                const double past_lo = lo.c * y - lo.s * x;    // |d| sin(angle - lower boundary)
                const double before_up = up.s * x - up.c * y;  // |d| sin(upper boundary - angle)
                if (past_lo > margin && before_up > margin) return k;
                // The guess was a sector off (it is within 1e-5 rad): step once.
                if (past_lo < -margin)
                    k = k == 0 ? segments_ - 1 : k - 1;
                else if (before_up < -margin)
                    k = k == segments_ - 1 ? 0 : k + 1;
                else
                    break;
            }
        }
        return sector_by_atan2(fx, fy, segments_);
    }

  private:
    static constexpr double kMarginRad = 1.0 / (1 << 16);  // 1.5e-5 rad, 64 float ulps at pi
    struct Direction {
        double c, s;
    };
    int segments_;
    double per_rad_ = 0;
    std::vector<Direction> boundary_;  // boundary k at 2 pi k / segments - pi, k = 0..segments
};

// Each bin's lowest point of one sector, without sorting; the buffers are kept between sectors
// (every bin slot back to empty after use).
struct BinScratch {
    std::vector<std::int32_t> bin;    // per member
    std::vector<float> low_z, low_r;  // per bin of the sector's span
    std::vector<std::uint8_t> state;  // 0: empty; 1: one lowest point; 2: a tie (below)
};

// The prototypes the sort by (bin, z) of sorted_prototypes gives, from one pass over the points:
// each bin's lowest point. False where that is not unique, when points of different range (or
// zeros of either sign) share the bin's lowest height: std::sort leaves their order, so which
// one is the prototype, to its own steps, and only running it tells. False also for bins out of
// a dense span (far outliers, odd bin sizes); the caller sorts then.
bool lowest_per_bin(std::span<const std::uint32_t> idx,
                    const float* range,
                    const float* height,
                    double bin_size_m,
                    BinScratch& s,
                    std::vector<Prototype>& protos) {
    s.bin.resize(idx.size());
    std::int32_t lo = std::numeric_limits<std::int32_t>::max(), hi = 0;
    for (std::size_t k = 0; k < idx.size(); ++k) {
        const double q = range[idx[k]] / bin_size_m;
        if (!(q >= 0 && q < (1 << 30))) return false;  // also NaN
        const auto b = static_cast<std::int32_t>(q);   // = the reference's int64 cast
        s.bin[k] = b;
        lo = std::min(lo, b);
        hi = std::max(hi, b);
    }
    const auto span = static_cast<std::size_t>(hi - lo) + 1;
    if (span > 16 * idx.size() + 1024) return false;
    if (s.state.size() < span) {
        s.state.resize(span, 0);
        s.low_z.resize(span);
        s.low_r.resize(span);
    }
    for (std::size_t k = 0; k < idx.size(); ++k) {
        const auto b = static_cast<std::size_t>(s.bin[k] - lo);
        const float z = height[idx[k]], r = range[idx[k]];
        if (s.state[b] == 0 || z < s.low_z[b]) {
            s.state[b] = 1;
            s.low_z[b] = z;
            s.low_r[b] = r;
        } else if (z == s.low_z[b] &&
                   (std::bit_cast<std::uint32_t>(r) != std::bit_cast<std::uint32_t>(s.low_r[b]) ||
                    std::bit_cast<std::uint32_t>(z) != std::bit_cast<std::uint32_t>(s.low_z[b]))) {
            s.state[b] = 2;
        }
    }
    protos.clear();
    bool unique = true;
    for (std::size_t b = 0; b < span; ++b) {
        if (s.state[b] == 0) continue;
        unique = unique && s.state[b] == 1;
        protos.push_back({s.low_r[b], s.low_z[b]});
        s.state[b] = 0;
    }
    return unique;
}

// Prototype per bin: the first of the points sorted by (bin, z), the lowest.
void sorted_prototypes(std::span<const std::uint32_t> idx,
                       const float* range,
                       const float* height,
                       double bin_size_m,
                       std::vector<Prototype>& protos) {
    std::vector<std::pair<std::int64_t, Prototype>> bins;
    bins.reserve(idx.size());
    for (std::uint32_t i : idx) {
        const double r = range[i];
        bins.push_back({static_cast<std::int64_t>(r / bin_size_m), {r, height[i]}});
    }
    std::sort(bins.begin(), bins.end(), [](const auto& a, const auto& b) {
        return a.first != b.first ? a.first < b.first : a.second.z < b.second.z;
    });
    protos.clear();
    for (std::size_t k = 0; k < bins.size(); ++k)
        if (k == 0 || bins[k].first != bins[k - 1].first) protos.push_back(bins[k].second);
}

// Each point's label from its sector's ground lines: the line covering its range, else the
// nearest one by range (the first of equals). Where the lines begin in order of range (bins grow
// with range), the scan stops at the first line covering r or beginning past it: no later line is
// nearer (gaps are never negative and rounding is monotonic), nor does an equal one replace it.
void label_points(std::span<const std::uint32_t> idx,
                  const float* range,
                  const float* height,
                  const std::vector<Line>& lines,
                  const GroundConfig& c,
                  std::vector<std::uint8_t>& ground) {
    bool by_range = true;
    for (std::size_t k = 0; k + 1 < lines.size(); ++k)
        by_range = by_range && lines[k].r_begin <= lines[k + 1].r_begin;
    for (std::uint32_t i : idx) {
        const double r = range[i];
        const Line* best = nullptr;
        double gap = std::numeric_limits<double>::infinity();
        for (const Line& l : lines) {
            const double g = r < l.r_begin ? l.r_begin - r : (r > l.r_end ? r - l.r_end : 0.0);
            if (g < gap) {
                gap = g;
                best = &l;
            }
            if (by_range && (!(r > l.r_end) || r < l.r_begin)) break;
        }
        // Beyond two bins from any ground line nothing is known about the ground.
        ground[i] =
            gap <= 2 * c.bin_size_m && std::abs(height[i] - best->at(r)) <= c.max_distance_m;
    }
}

// The value std::nth_element puts at rank k of z, without ordering all of z: a sample of z
// brackets rank k (Floyd and Rivest 1975, "Expected time bounds for selection"), one pass counts
// the values below the bracket and gathers those in it, and std::nth_element orders only these.
// Where the bracket misses rank k, and for small z, z is ordered whole. Where the value is a zero
// its sign may differ from the one std::nth_element on all of z gives, which changes no label:
// the ground height is only subtracted from heights and the difference's magnitude compared.
// No NaN in z (they have no place in the order; the caller orders those z whole, as before).
float nth_value(std::span<float> z, std::size_t k) {
    constexpr std::size_t kSample = 2048, kHalfBracket = 64;  // +-4.7 sigma at k = n / 10
    const std::size_t n = z.size();
    if (n >= 16 * kSample) {
        std::vector<float> sample(kSample);
        for (std::size_t i = 0; i < kSample; ++i) sample[i] = z[i * n / kSample];
        std::sort(sample.begin(), sample.end());
        const std::size_t j = k * kSample / n;
        const float lo =
            j >= kHalfBracket ? sample[j - kHalfBracket] : -std::numeric_limits<float>::infinity();
        const float hi = sample[std::min(j + kHalfBracket, kSample - 1)];
        const auto in = std::make_unique_for_overwrite<float[]>(n);
        std::size_t below = 0, m = 0;
        for (const float v : z) {
            below += v < lo;
            in[m] = v;
            m += !(v < lo) && !(hi < v);
        }
        if (below <= k && k < below + m) {
            float* nth = in.get() + (k - below);
            std::nth_element(in.get(), nth, in.get() + m);
            return *nth;
        }
    }
    const auto nth = z.begin() + static_cast<std::ptrdiff_t>(k);
    std::nth_element(z.begin(), nth, z.end());
    return *nth;
}

}  // namespace

std::vector<std::uint8_t> segment_ground(std::span<const Eigen::Vector3f> points,
                                         const Eigen::Vector3f& sensor,
                                         const GroundConfig& c,
                                         int threads) {
    const std::size_t n = points.size();
    std::vector<std::uint8_t> ground(n, 0);
    const int segments = std::max(1, c.segments);
    // Sector, range and height over the sensor of every finite point (sector -1 for the others,
    // whose range and height stay unset).
    const Sectors sectors(segments);
    const auto sector = std::make_unique_for_overwrite<std::int32_t[]>(n);
    const auto range = std::make_unique_for_overwrite<float[]>(n);
    const auto height = std::make_unique_for_overwrite<float[]>(n);
    parallel_for_chunks(
        n, threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t i = begin; i < end; ++i) {
                if (!is_finite(points[i])) {
                    sector[i] = -1;
                    continue;
                }
                const Eigen::Vector3f d = points[i] - sensor;
                sector[i] = sectors(d.x(), d.y());
                range[i] = hypot_float(d.x(), d.y());  // = std::hypot of the floats, inline
                height[i] = d.z();
            }
        },
        4096);
    // The points by sector (a counting sort: each sector's in point order), and the finite
    // points' heights in point order (what the reference's percentile ordered).
    std::vector<std::uint32_t> start(static_cast<std::size_t>(segments) + 1, 0);
    const bool estimate_ground = std::isnan(-c.sensor_height_m);
    const auto z = std::make_unique_for_overwrite<float[]>(estimate_ground ? n : 0);
    std::size_t finite = 0;
    bool nan_height = false;  // only with a NaN sensor
    for (std::size_t i = 0; i < n; ++i) {
        if (sector[i] < 0) continue;
        ++start[static_cast<std::size_t>(sector[i]) + 1];
        if (estimate_ground) {
            z[finite] = height[i];
            nan_height = nan_height || std::isnan(height[i]);
        }
        ++finite;
    }
    for (std::size_t s = 0; s < static_cast<std::size_t>(segments); ++s) start[s + 1] += start[s];
    const auto order = std::make_unique_for_overwrite<std::uint32_t[]>(finite);
    {
        std::vector<std::uint32_t> next(start.begin(), start.end() - 1);
        for (std::size_t i = 0; i < n; ++i)
            if (sector[i] >= 0)
                order[next[static_cast<std::size_t>(sector[i])]++] = static_cast<std::uint32_t>(i);
    }
    // Ground height under the sensor.
    double ground_z = -c.sensor_height_m;
    if (estimate_ground) {
        if (finite == 0) return ground;
        if (!nan_height) {
            ground_z = nth_value({z.get(), finite}, finite / 10);
        } else {  // the reference's own steps
            float* nth = z.get() + finite / 10;
            std::nth_element(z.get(), nth, z.get() + finite);
            ground_z = *nth;
        }
    }
    parallel_for_chunks(
        static_cast<std::size_t>(segments), threads,
        [&](std::size_t begin, std::size_t end) {
            BinScratch scratch;
            std::vector<Prototype> protos;
            for (std::size_t s = begin; s < end; ++s) {
                const std::span<const std::uint32_t> idx(order.get() + start[s],
                                                         start[s + 1] - start[s]);
                if (idx.empty()) continue;
                if (!lowest_per_bin(idx, range.get(), height.get(), c.bin_size_m, scratch, protos))
                    sorted_prototypes(idx, range.get(), height.get(), c.bin_size_m, protos);
                const std::vector<Line> lines = ground_lines(protos, ground_z, c);
                if (lines.empty()) continue;
                label_points(idx, range.get(), height.get(), lines, c, ground);
            }
        },
        16);
    return ground;
}

namespace detail {

std::vector<std::int32_t> ground_sectors(std::span<const Eigen::Vector3f> points,
                                         const Eigen::Vector3f& sensor,
                                         int segments) {
    segments = std::max(1, segments);
    const Sectors sectors(segments);
    std::vector<std::int32_t> sector(points.size(), -1);
    for (std::size_t i = 0; i < points.size(); ++i) {
        if (!is_finite(points[i])) continue;
        const Eigen::Vector3f d = points[i] - sensor;
        sector[i] = sectors(d.x(), d.y());
    }
    return sector;
}

float tenth_percentile(std::vector<float> heights) {
    const std::size_t k = heights.size() / 10;
    if (std::none_of(heights.begin(), heights.end(), [](float v) { return std::isnan(v); }))
        return nth_value(heights, k);
    std::nth_element(heights.begin(), heights.begin() + static_cast<std::ptrdiff_t>(k),
                     heights.end());
    return heights[k];
}

}  // namespace detail

}  // namespace mapdiff::occupancy
