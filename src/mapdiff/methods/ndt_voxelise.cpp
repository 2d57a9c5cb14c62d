// ndt::voxelise: a scan cut into NDT cells, the per-frame cost of every NDT change detector.
//
// Frames often arrive in no spatial order (a resampled or merged cloud), so consecutive points
// rarely share a voxel and a hash probe per point dominated (82 % of ndt-class's instructions on
// a 217k-point frame). Instead: one pass for the frame's key box, then one pass that finds each
// point's voxel by an index computation into a dense box of slots (a hash only for a box too large
// to clear cheaply) and adds the point to that voxel's running moments. Voxels are numbered in
// order of their first point and each voxel's sums take its points in scan order about the same
// anchor, so the cells are bit for bit those of a hash probe per point.

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "mapdiff/methods/ndt_map.hpp"

namespace mapdiff::ndt {

namespace {

// Running moments of one voxel about its first point (the anchor): subtracting a point of the
// voxel keeps the double sums small, so the covariance does not lose digits to cancellation.
struct Sums {
    Eigen::Vector3d s1 = Eigen::Vector3d::Zero();
    // sum d d^T, upper triangle (xx, xy, xz, yy, yz, zz): the lower one repeats the same products.
    double s2[6] = {0, 0, 0, 0, 0, 0};
    std::uint32_t n = 0;
};

inline void accumulate(Sums& s, const Eigen::Vector3f& anchor, const Eigen::Vector3f& p) {
    const Eigen::Vector3d d = p.cast<double>() - anchor.cast<double>();
    s.s1 += d;
    s.s2[0] += d.x() * d.x();
    s.s2[1] += d.x() * d.y();
    s.s2[2] += d.x() * d.z();
    s.s2[3] += d.y() * d.y();
    s.s2[4] += d.y() * d.z();
    s.s2[5] += d.z() * d.z();
    ++s.n;
}

// Mean and sample covariance from the moments: cov = (S2 - n m m^T) / (n - 1), m = S1 / n, both
// about the anchor (Silva Filho et al. eq. 13 rearranged for one pass).
NdtCell cell_of(const Sums& s,
                const Eigen::Vector3f& anchor,
                int min_points,
                double min_eigen_ratio) {
    const Eigen::Vector3d m = s.s1 / s.n;
    const Eigen::Vector3d mean = anchor.cast<double>() + m;
    if (s.n < static_cast<std::uint32_t>(std::max(min_points, 2))) {
        NdtCell cell;
        cell.count = s.n;
        cell.mean = mean;
        return cell;
    }
    Eigen::Matrix3d s2;
    s2 << s.s2[0], s.s2[1], s.s2[2], s.s2[1], s.s2[3], s.s2[4], s.s2[2], s.s2[4], s.s2[5];
    const Eigen::Matrix3d cov = (s2 - s.n * m * m.transpose()) / (s.n - 1.0);
    return ndt_cell_from_moments(s.n, mean, cov, min_eigen_ratio);
}

// The voxel-key box of the finite points (lo > hi when there are none). floor(x / s) does not
// decrease with x, so the keys of the coordinate extremes bound every key.
struct KeyBox {
    VoxelKey lo{1, 1, 1}, hi{0, 0, 0};
    bool empty() const { return lo.x > hi.x; }
    double volume() const {
        return empty() ? 0.0
                       : (double(hi.x) - lo.x + 1) * (double(hi.y) - lo.y + 1) *
                             (double(hi.z) - lo.z + 1);
    }
};

KeyBox key_box(const std::vector<Eigen::Vector3f>& points, float inv_voxel_size) {
    constexpr float kBig = std::numeric_limits<float>::max();
    float lx = kBig, ly = kBig, lz = kBig, hx = -kBig, hy = -kBig, hz = -kBig;
    for (const Eigen::Vector3f& p : points) {
        if (!p.allFinite()) continue;
        lx = std::min(lx, p.x()), ly = std::min(ly, p.y()), lz = std::min(lz, p.z());
        hx = std::max(hx, p.x()), hy = std::max(hy, p.y()), hz = std::max(hz, p.z());
    }
    if (lx > hx) return {};
    return {voxel_key({lx, ly, lz}, inv_voxel_size), voxel_key({hx, hy, hz}, inv_voxel_size)};
}

// The voxels of a scan, numbered in order of their first point, with that point (the anchor).
struct Grouping {
    std::vector<VoxelKey> keys;
    std::vector<Eigen::Vector3f> anchors;
};

// Numbers every finite point's voxel into point_voxel (-1 for the others); `slot(key)` is the
// voxel's number (-1 until numbered).
template <class Slot>
void number_points(const std::vector<Eigen::Vector3f>& points,
                   float inv_voxel_size,
                   Slot slot,
                   Grouping& g,
                   std::int32_t* point_voxel) {
    const std::size_t n = points.size();
    const Eigen::Vector3f* p = points.data();
    for (std::size_t i = 0; i < n; ++i) {
        if (!p[i].allFinite()) {
            point_voxel[i] = -1;
            continue;
        }
        const VoxelKey k = voxel_key(p[i], inv_voxel_size);
        std::int32_t& s = slot(k);
        if (s < 0) {
            s = static_cast<std::int32_t>(g.keys.size());
            g.keys.push_back(k);
            g.anchors.push_back(p[i]);
        }
        point_voxel[i] = s;
    }
}

Grouping group(const std::vector<Eigen::Vector3f>& points,
               double voxel_size_m,
               std::int32_t* point_voxel) {
    const float inv = static_cast<float>(1.0 / voxel_size_m);
    Grouping g;
    const KeyBox box = key_box(points, inv);
    // A dense box of slots while clearing it costs no more than a few words per point: a stray
    // far point must not turn one frame into a huge array to clear.
    const double max_slots = std::max(4.0 * static_cast<double>(points.size()), 65536.0);
    if (box.volume() <= max_slots) {
        const std::size_t dx = static_cast<std::size_t>(box.hi.x - box.lo.x) + 1,
                          dxy = dx * (static_cast<std::size_t>(box.hi.y - box.lo.y) + 1);
        std::vector<std::int32_t> slots(static_cast<std::size_t>(box.volume()), -1);
        std::int32_t* base = slots.data();
        const VoxelKey lo = box.lo;
        number_points(
            points, inv,
            [=](const VoxelKey& k) -> std::int32_t& {
                return base[static_cast<std::size_t>(k.z - lo.z) * dxy +
                            static_cast<std::size_t>(k.y - lo.y) * dx +
                            static_cast<std::size_t>(k.x - lo.x)];
            },
            g, point_voxel);
    } else {
        VoxelMap<std::int32_t> slots(voxel_size_m);
        number_points(
            points, inv,
            [&](const VoxelKey& k) -> std::int32_t& {
                const std::uint32_t c = slots.insert(k);
                std::int32_t& s = slots.cells()[c];
                if (c == g.keys.size()) s = -1;  // just inserted
                return s;
            },
            g, point_voxel);
    }
    return g;
}

}  // namespace

ScanCells voxelise(const PointCloud& scan,
                   double voxel_size_m,
                   int min_points,
                   double min_eigen_ratio) {
    ScanCells out;
    out.cells = VoxelMap<NdtCell>(voxel_size_m);
    out.point_voxel.resize(scan.size());
    const Grouping g = group(scan.points, voxel_size_m, out.point_voxel.data());
    // The moments, in scan order within each voxel.
    std::vector<Sums> sums(g.keys.size());
    const Eigen::Vector3f* p = scan.points.data();
    const std::int32_t* pv = out.point_voxel.data();
    for (std::size_t i = 0, n = scan.size(); i < n; ++i)
        if (pv[i] >= 0) accumulate(sums[static_cast<std::size_t>(pv[i])], g.anchors[pv[i]], p[i]);
    out.cells.reserve(sums.size());
    for (std::size_t c = 0; c < sums.size(); ++c)
        out.cells[g.keys[c]] = cell_of(sums[c], g.anchors[c], min_points, min_eigen_ratio);
    return out;
}

}  // namespace mapdiff::ndt
