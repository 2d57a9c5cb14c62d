#include "mapdiff/align/align.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include "mapdiff/align/degeneracy.hpp"
#include "mapdiff/align/icp.hpp"
#include "mapdiff/align/ndt_registration.hpp"
#include "mapdiff/align/particle_filter.hpp"
#include "mapdiff/core/downsample.hpp"

namespace mapdiff::align {

std::string_view method_name(Method method) {
    switch (method) {
        case Method::Icp:
            return "icp";
        case Method::Ndt:
            return "ndt";
        case Method::ParticleFilter:
            return "pf";
    }
    return "?";
}

Expected<Method> parse_method(std::string_view name) {
    if (name == "icp") return Method::Icp;
    if (name == "ndt") return Method::Ndt;
    if (name == "pf") return Method::ParticleFilter;
    return make_error("unknown alignment method '" + std::string(name) + "' (known: icp, ndt, pf)");
}

std::string validate(const AlignConfig& c) {
    if (!(c.voxel_size_m > 0)) return "voxel_size_m must be > 0";
    if (c.levels < 1 || c.levels > 8) return "levels must be in 1..8";
    if (c.max_iterations < 1) return "max_iterations must be >= 1";
    if (!(c.max_correspondence_m > 0)) return "max_correspondence_m must be > 0";
    if (!(c.min_correspondence_m >= 0) || !(c.kernel_scale_m >= 0))
        return "min_correspondence_m and kernel_scale_m must be >= 0";
    if (c.normal_neighbours < 3) return "normal_neighbours must be >= 3";
    if (!(c.covariance_voxel_m >= 0)) return "covariance_voxel_m must be >= 0";
    if (c.fine_points < 0 || !(c.fine_correspondence_m > 0) || !(c.fine_kernel_scale_m > 0))
        return "fine_points must be >= 0, fine_correspondence_m and fine_kernel_scale_m > 0";
    if (!(c.ndt_resolution_m > 0)) return "ndt_resolution_m must be > 0";
    if (!(c.ndt_outlier_ratio > 0 && c.ndt_outlier_ratio < 1))
        return "ndt_outlier_ratio must be in (0, 1)";
    if (c.pf_particles < 2 || c.pf_iterations < 1 || c.pf_scan_points < 1)
        return "pf_particles >= 2, pf_iterations >= 1 and pf_scan_points >= 1";
    if (c.pf_refine != "ndt" && c.pf_refine != "icp") return "pf_refine must be ndt or icp";
    if (!(c.degenerate_min_information >= 0 && c.degenerate_min_information < 1))
        return "degenerate_min_information must be in [0, 1)";
    if (!(c.min_inlier_ratio >= 0 && c.min_inlier_ratio <= 1))
        return "min_inlier_ratio must be in [0, 1]";
    return {};
}

namespace {

Eigen::Isometry3d translation(const Eigen::Vector3d& t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = t;
    return T;
}

ScanLevel voxel_level(const PointCloud& scan, double voxel_m) {
    ScanLevel level;
    level.points = voxel_downsample(scan, voxel_m).points;
    level.voxel_m = voxel_m;
    return level;
}

// Scan levels, coarsest first: voxel v * 2^(levels-1-l), at least `min_voxel` for NDT.
std::vector<ScanLevel> scan_levels(const PointCloud& scan, double base_voxel, int levels) {
    std::vector<ScanLevel> out;
    for (int l = 0; l < levels; ++l) {
        const double v = base_voxel * std::pow(2.0, levels - 1 - l);
        out.push_back(voxel_level(scan, v));
    }
    return out;
}

// The cloud the covariances' neighbours come from: every finite point, or a voxel grid.
std::vector<Eigen::Vector3f> neighbourhood_cloud(const PointCloud& cloud, double voxel_m) {
    if (voxel_m > 0) return voxel_downsample(cloud, voxel_m).points;
    std::vector<Eigen::Vector3f> out;
    out.reserve(cloud.size());
    for (const auto& p : cloud.points)
        if (is_finite(p)) out.push_back(p);
    return out;
}

// About n of `points`, evenly strided in their order (which keeps the sensor's density), then
// one per 1 cm voxel: no-returns stacked at the sensor and duplicated points count once.
std::vector<Eigen::Vector3f> fine_sample(const std::vector<Eigen::Vector3f>& points,
                                         std::size_t n) {
    PointCloud picked;
    const double step = std::max(1.0, static_cast<double>(points.size()) / static_cast<double>(n));
    for (double i = 0; i < static_cast<double>(points.size()); i += step)
        picked.points.push_back(points[static_cast<std::size_t>(i)]);
    return voxel_downsample(picked, 0.01).points;
}

// ICP's levels. Without a fine level (the default), the voxel levels, each with covariances from
// its own points. With one (fine_points > 0), the fine sample of the scan's own points in place
// of the finest voxel level, which it makes redundant, and every level's covariances from the
// full-resolution neighbourhoods (covariance_voxel_m).
std::vector<ScanLevel> icp_scan_levels(const PointCloud& scan,
                                       const std::vector<ScanLevel>& voxel_levels,
                                       const AlignConfig& cfg,
                                       int threads) {
    std::vector<ScanLevel> out = voxel_levels;
    if (cfg.fine_points == 0) {
        for (auto& level : out)
            add_covariances(std::span(&level, 1), level.points, cfg.normal_neighbours, threads);
        return out;
    }
    const auto neighbourhood = neighbourhood_cloud(scan, cfg.covariance_voxel_m);
    if (out.size() > 1) out.pop_back();
    ScanLevel fine;
    fine.points = fine_sample(neighbourhood, static_cast<std::size_t>(cfg.fine_points));
    fine.voxel_m = cfg.voxel_size_m;
    fine.gate_m = cfg.fine_correspondence_m;
    fine.kernel_m = cfg.fine_kernel_scale_m;
    fine.residual_gate_m = cfg.fine_residual_gate_m;
    out.push_back(std::move(fine));
    add_covariances(out, neighbourhood, cfg.normal_neighbours, threads);
    return out;
}

std::vector<NdtLevel> ndt_levels(const PointCloud& ref, const AlignConfig& cfg, int threads) {
    std::vector<NdtLevel> out;
    for (int l = 0; l < cfg.levels; ++l)
        out.push_back(make_ndt_level(ref, cfg.ndt_resolution_m * std::pow(2.0, cfg.levels - 1 - l),
                                     cfg.ndt_outlier_ratio, threads));
    return out;
}

// Share of the points within `gate` of the reference, and their RMS distance.
void measure_fit(const IcpTarget& target,
                 const std::vector<Eigen::Vector3f>& points,
                 const Eigen::Isometry3d& pose,
                 double gate,
                 int threads,
                 AlignResult& r) {
    const auto moved = transform_points(points, pose, threads);
    std::vector<Neighbor> nn(moved.size());
    target.tree.nearest_all(moved, static_cast<float>(gate), nn, threads);
    double sum = 0;
    std::size_t inliers = 0;
    for (const auto& n : nn)
        if (n.index >= 0) {
            sum += n.distance_sq;
            ++inliers;
        }
    r.inlier_ratio = moved.empty() ? 0.0 : static_cast<double>(inliers) / moved.size();
    r.fitness = r.inlier_ratio;
    r.rmse_m = inliers ? std::sqrt(sum / inliers) : 0.0;
}

std::vector<Eigen::Vector3f> subsample(const std::vector<Eigen::Vector3f>& pts,
                                       std::size_t n,
                                       int seed) {
    if (pts.size() <= n) return pts;
    std::vector<Eigen::Vector3f> out = pts;
    std::mt19937_64 rng(static_cast<std::uint64_t>(seed) + 7);
    std::shuffle(out.begin(), out.end(), rng);
    out.resize(n);
    return out;
}

}  // namespace

bool only_degenerate(const AlignResult& r) {
    return !r.converged && r.degenerate && r.message.starts_with("degenerate");
}

struct ReferenceModel {
    IcpTarget target;           // always: ICP, the fitness and the degeneracy test use it
    std::vector<NdtLevel> ndt;  // ndt and pf only, coarsest first
};

Expected<PreparedReference> prepare_reference(const PointCloud& reference,
                                              Method method,
                                              const AlignConfig& cfg,
                                              const RunContext& ctx) {
    if (std::string p = validate(cfg); !p.empty()) return make_error("align: " + p);
    if (reference.size() == count_nonfinite(reference))
        return make_error("align: the reference has no finite points");
    ctx.report("align: preparing the reference", 0.0);
    // The points stay relative to the reference's origin (the solvers' frame, see align()).
    PointCloud ref_local = reference;
    ref_local.fields.clear();
    // The target's covariances come from the neighbourhoods its scan levels use (see
    // icp_scan_levels): its own voxels, or with a fine level the full-resolution points.
    const auto neighbourhood = cfg.fine_points > 0
                                   ? neighbourhood_cloud(ref_local, cfg.covariance_voxel_m)
                                   : std::vector<Eigen::Vector3f>{};
    auto model = std::make_shared<ReferenceModel>(ReferenceModel{
        make_icp_target(voxel_downsample(ref_local, cfg.voxel_size_m).points,
                        cfg.fine_points > 0 ? &neighbourhood : nullptr, cfg.normal_neighbours,
                        ctx.threads),
        method == Method::Icp ? std::vector<NdtLevel>{} : ndt_levels(ref_local, cfg, ctx.threads)});
    return PreparedReference{method, cfg, reference.origin, std::move(model)};
}

Expected<AlignResult> align(const PointCloud& reference,
                            const PointCloud& scan,
                            const Eigen::Isometry3d& initial,
                            Method method,
                            const AlignConfig& cfg,
                            const RunContext& ctx) {
    auto prepared = prepare_reference(reference, method, cfg, ctx);
    if (!prepared) return prepared.error();
    return align(*prepared, scan, initial, ctx);
}

Expected<AlignResult> align(const PreparedReference& reference,
                            const PointCloud& scan,
                            const Eigen::Isometry3d& initial,
                            const RunContext& ctx) {
    Stopwatch clock;
    if (!reference.model) return make_error("align: the reference was not prepared");
    if (scan.size() == count_nonfinite(scan))
        return make_error("align: the scan has no finite points");
    const Method method = reference.method;
    const AlignConfig& cfg = reference.config;
    const IcpTarget& target = reference.model->target;
    const std::vector<NdtLevel>& ndt = reference.model->ndt;
    const int threads = ctx.threads;
    // Work relative to the reference's origin: local = T(-ref.origin) * pose * T(scan.origin).
    const Eigen::Isometry3d to_local = translation(-reference.origin);
    const Eigen::Isometry3d from_scan = translation(scan.origin);
    Eigen::Isometry3d pose = to_local * initial * from_scan;

    const bool by_icp =
        method == Method::Icp || (method == Method::ParticleFilter && cfg.pf_refine == "icp");
    // The voxel levels; the fitness and the degeneracy test use the finest, with or without ICP's
    // fine level, so their figures keep their meaning.
    const auto levels = scan_levels(scan, cfg.voxel_size_m, cfg.levels);
    const ScanLevel& voxel_finest = levels.back();
    const auto icp_levels =
        by_icp ? icp_scan_levels(scan, levels, cfg, threads) : std::vector<ScanLevel>{};
    const auto ndt_scan = [&] {
        std::vector<ScanLevel> out;
        for (int l = 0; l < cfg.levels; ++l) {
            const double res = cfg.ndt_resolution_m * std::pow(2.0, cfg.levels - 1 - l);
            const double v = std::max(cfg.voxel_size_m, res / 4.0);
            out.push_back(voxel_level(scan, v));
        }
        return out;
    };

    const auto ndt_pts = method == Method::Icp ? std::vector<ScanLevel>{} : ndt_scan();
    const auto refine = [&](const Eigen::Isometry3d& from, const Constraint* remap) {
        return by_icp ? icp_refine(target, icp_levels, from, cfg, threads, remap)
                      : ndt_refine(ndt, ndt_pts, from, cfg, threads, remap);
    };

    AlignResult result;
    int pf_iterations = 0;
    if (method == Method::ParticleFilter) {
        ctx.report("align: particle filter", 0.2);
        const auto sample = subsample(ndt_pts.front().points,
                                      static_cast<std::size_t>(cfg.pf_scan_points), cfg.seed);
        const PfOutcome pf = particle_filter(ndt.front(), sample, pose, cfg, threads);
        pose = pf.pose;
        pf_iterations = pf.iterations;
    }
    ctx.report(by_icp ? "align: ICP" : "align: NDT", 0.6);
    Estimate est = refine(pose, nullptr);
    const double gate = cfg.inlier_distance_m > 0 ? cfg.inlier_distance_m : 3.0 * cfg.voxel_size_m;
    const auto constraint_at = [&](const Eigen::Isometry3d& p) {
        Constraint c = analyse_constraint(target, transform_points(voxel_finest.points, p, threads),
                                          gate, cfg.degenerate_min_information, threads);
        c.centre_in_scan = p.inverse() * c.centre;  // follows the scan while remapping
        return c;
    };
    result.constraint = constraint_at(est.pose);
    result.degenerate = result.constraint.weak_directions > 0;
    // Remapping keeps the weak directions at the initial pose: meaningful from a local initial
    // guess, not from the particle filter's arbitrary pick along a degenerate direction.
    if (result.degenerate && cfg.remap_degenerate && method != Method::ParticleFilter) {
        ctx.report("align: remapped refinement", 0.8);
        const int first = est.iterations;
        est = refine(pose, &result.constraint);
        est.iterations += first;
        result.remapped = true;
    }
    est.iterations += pf_iterations;
    result.iterations = est.iterations;
    result.converged = est.converged;
    result.message = est.message;
    measure_fit(target, voxel_finest.points, est.pose, gate, threads, result);
    if (result.converged && result.inlier_ratio < cfg.min_inlier_ratio) {
        result.converged = false;
        result.message = "only " + std::to_string(static_cast<int>(100 * result.inlier_ratio)) +
                         " % of the scan lies within " + std::to_string(gate) +
                         " m of the reference (min_inlier_ratio " +
                         std::to_string(cfg.min_inlier_ratio) + ")";
    }
    if (result.converged && result.degenerate) {
        result.converged = false;
        result.message = "degenerate: the scan does not determine " +
                         std::to_string(result.constraint.weak_directions) +
                         " of the 6 pose directions (information below " +
                         std::to_string(cfg.degenerate_min_information) +
                         "): " + result.constraint.weak +
                         (result.remapped ? "; refined in the other directions only, the weak ones "
                                            "keep the initial pose"
                                          : "");
    }
    if (result.converged) result.message = "converged";
    result.pose = translation(reference.origin) * est.pose * translation(-scan.origin);
    result.time_ms = clock.ms();
    return result;
}

}  // namespace mapdiff::align
