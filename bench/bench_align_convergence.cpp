// Convergence trials of `mapdiff::align` on a simulated scene with exact poses: random initial
// errors around each scan's true pose, and the share that converge close to it.
//
//   bench_align_convergence [--scenario office] [--seed 1] [--trials 100] [--methods icp,ndt,pf]
//                           [--max-m 0.5] [--max-deg 10] [--scan-step 1] [--set key=value ...]
//                           [--align-set key=value ...] [--tsv FILE]
//
// icp and ndt: the initial pose is truth * d, d a rotation of uniform angle in [0, 10 deg] about
// a uniform random axis and a translation of uniform length in [0, 0.5 m] in a uniform random
// direction (in the sensor's frame, so the sensor itself is displaced by exactly that length).
// pf: a ground robot's unknowns: x, y uniform in a disc of radius 2 m, yaw uniform in
// +-45 deg, z +-5 cm, roll and pitch +-1 deg, about the sensor's position. A trial succeeds when
// align() reports converged and the pose is within 5 cm and 1 deg of the truth; a pose reported
// as converged but farther is counted as "wrong, unflagged". The trials of each method use the
// scans of the scenario in turn (every --scan-step-th) and draw from std::mt19937_64(seed + method
// index), so every run with the same arguments draws the same initial poses. --set passes scenario
// settings, --align-set alignment settings (AlignConfig's keys, as `mapdiff align --set`).
// A result flagged degenerate is also checked in the directions it did determine: the remaining
// correction to the truth, projected onto its well-constrained directions (as remapping does),
// within 5 cm and 1 deg counts as "degenerate, determined part right".

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/align/degeneracy.hpp"
#include "mapdiff/sim/scenario.hpp"

using namespace mapdiff;

namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

struct Options {
    std::string scenario = "office";
    std::uint64_t seed = 1;
    int trials = 100;
    int scan_step = 1;  // trial t uses scan (t * scan_step) mod the scan count
    std::vector<align::Method> methods{align::Method::Icp, align::Method::Ndt,
                                       align::Method::ParticleFilter};
    sim::ScenarioSettings settings;
    align::AlignConfig align;
    std::string tsv;
    double max_m = 0.5, max_deg = 10.0;  // icp / ndt bounds
};

// The few alignment settings the convergence study varies.
bool set_align(align::AlignConfig& c, const std::string& key, const std::string& value) {
    if (key == "degenerate_min_information")
        c.degenerate_min_information = std::stod(value);
    else if (key == "remap_degenerate")
        c.remap_degenerate = value == "true" || value == "1";
    else if (key == "voxel_size_m")
        c.voxel_size_m = std::stod(value);
    else if (key == "max_correspondence_m")
        c.max_correspondence_m = std::stod(value);
    else if (key == "pf_refine")
        c.pf_refine = value;
    else
        return false;
    return align::validate(c).empty();
}

bool parse(int argc, char** argv, Options& o) {
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (i + 1 >= argc) return false;
        const std::string v = argv[++i];
        if (a == "--scenario") {
            o.scenario = v;
        } else if (a == "--seed") {
            o.seed = std::stoull(v);
        } else if (a == "--trials") {
            o.trials = std::stoi(v);
        } else if (a == "--scan-step") {
            o.scan_step = std::stoi(v);
        } else if (a == "--max-m") {
            o.max_m = std::stod(v);
        } else if (a == "--max-deg") {
            o.max_deg = std::stod(v);
        } else if (a == "--tsv") {
            o.tsv = v;
        } else if (a == "--set") {
            const auto eq = v.find('=');
            if (eq == std::string::npos) return false;
            o.settings.emplace_back(v.substr(0, eq), v.substr(eq + 1));
        } else if (a == "--align-set") {
            const auto eq = v.find('=');
            if (eq == std::string::npos || !set_align(o.align, v.substr(0, eq), v.substr(eq + 1)))
                return false;
        } else if (a == "--methods") {
            o.methods.clear();
            std::size_t start = 0;
            while (start <= v.size()) {
                const auto comma = std::min(v.find(',', start), v.size());
                auto m = align::parse_method(v.substr(start, comma - start));
                if (!m) return false;
                o.methods.push_back(*m);
                start = comma + 1;
            }
        } else {
            return false;
        }
    }
    return o.trials > 0 && o.scan_step > 0;
}

struct PoseError {
    double translation_m = 0, rotation_deg = 0;
};

PoseError pose_error(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
    const Eigen::Isometry3d d = a.inverse() * b;
    return {d.translation().norm(), Eigen::AngleAxisd(d.linear()).angle() / kDeg};
}

// The correction from `pose` to `truth` in the directions `c` determines: the left increment
// truth * pose^-1 (in the reference-origin frame the constraint lives in), projected.
PoseError determined_error(const Eigen::Isometry3d& pose,
                           const Eigen::Isometry3d& truth,
                           const Eigen::Vector3d& origin,
                           const align::Constraint& c) {
    Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
    shift.translation() = origin;
    const Eigen::Isometry3d C = shift.inverse() * truth * pose.inverse() * shift;
    const Eigen::AngleAxisd aa(C.linear());
    Eigen::Matrix<double, 6, 1> delta;
    delta << aa.angle() * aa.axis(), C.translation();
    const auto p = align::remap_step(delta, c, c.centre);
    // Rotation, and the motion of the scan's centroid.
    return {(p.tail<3>() + p.head<3>().cross(c.centre)).norm(), p.head<3>().norm() / kDeg};
}

// icp / ndt: truth * d, d up to t_m and r_deg in uniform random directions.
Eigen::Isometry3d local_start(std::mt19937_64& rng,
                              const Eigen::Isometry3d& truth,
                              double max_m,
                              double max_deg) {
    std::normal_distribution<double> n(0, 1);
    std::uniform_real_distribution<double> u(0, 1);
    const Eigen::Vector3d axis(n(rng), n(rng), n(rng)), dir(n(rng), n(rng), n(rng));
    Eigen::Isometry3d d = Eigen::Isometry3d::Identity();
    d.linear() = Eigen::AngleAxisd(u(rng) * max_deg * kDeg, axis.normalized()).toRotationMatrix();
    d.translation() = dir.normalized() * u(rng) * max_m;
    return truth * d;
}

// pf: x, y in a 2 m disc, yaw +-45 deg, small z and tilt, about the sensor's position.
Eigen::Isometry3d global_start(std::mt19937_64& rng, const Eigen::Isometry3d& truth) {
    std::uniform_real_distribution<double> u(-1, 1);
    std::uniform_real_distribution<double> u01(0, 1);
    const double a = u(rng) * std::numbers::pi, len = 2.0 * std::sqrt(u01(rng));
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(45.0 * kDeg * u(rng), Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(1.0 * kDeg * u(rng), Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(1.0 * kDeg * u(rng), Eigen::Vector3d::UnitY()))
                                  .toRotationMatrix();
    Eigen::Isometry3d start = truth;
    start.linear() = R * truth.linear();
    start.translation() += Eigen::Vector3d(len * std::cos(a), len * std::sin(a), 0.05 * u(rng));
    return start;
}

double percentile(std::vector<double> v, double p) {
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    return v[static_cast<std::size_t>(std::min<double>(v.size() - 1, p * (v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    if (!parse(argc, argv, o)) {
        std::fprintf(stderr,
                     "usage: %s [--scenario office] [--seed 1] [--trials 100] "
                     "[--methods icp,ndt,pf] [--max-m 0.5] [--max-deg 10] [--scan-step 1] "
                     "[--set key=value ...] "
                     "[--align-set key=value ...] [--tsv FILE]\n",
                     argv[0]);
        return 2;
    }
    RunContext ctx;
    const auto t0 = std::chrono::steady_clock::now();
    auto sim = sim::simulate_scenario(o.scenario, o.seed, o.settings, ctx);
    if (!sim) {
        std::fprintf(stderr, "bench_align_convergence: %s\n", sim.error().message.c_str());
        return 1;
    }
    const double sim_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf(
        "scenario %s seed %llu: reference %zu points, %zu scans (%zu..%zu points), %.1f s\n",
        o.scenario.c_str(), static_cast<unsigned long long>(o.seed), sim->reference.size(),
        sim->scans.size(),
        std::min_element(
            sim->scans.begin(), sim->scans.end(),
            [](const auto& a, const auto& b) { return a.cloud.size() < b.cloud.size(); })
            ->cloud.size(),
        std::max_element(
            sim->scans.begin(), sim->scans.end(),
            [](const auto& a, const auto& b) { return a.cloud.size() < b.cloud.size(); })
            ->cloud.size(),
        sim_s);
    std::ofstream tsv;
    if (!o.tsv.empty()) {
        tsv.open(o.tsv);
        tsv << "method\ttrial\tscan\tstart_m\tstart_deg\terror_m\terror_deg\tconverged\t"
               "degenerate\tweak_directions\tmin_information\tdetermined_error_m\t"
               "determined_error_deg\ttime_ms\n";
    }
    std::printf(
        "| method | initial error | trials | success (5 cm, 1 deg) | flagged not converged | "
        "of which degenerate (determined part right) | wrong, unflagged | median error of "
        "successes | time ms median (p90, max) |\n"
        "|---|---|---|---|---|---|---|---|---|\n");
    for (std::size_t mi = 0; mi < o.methods.size(); ++mi) {
        const align::Method m = o.methods[mi];
        const bool pf = m == align::Method::ParticleFilter;
        std::mt19937_64 rng(o.seed + mi);
        int success = 0, flagged = 0, wrong = 0, degenerate = 0, determined_right = 0;
        std::vector<double> times, err_m, err_deg;
        for (int t = 0; t < o.trials; ++t) {
            const std::size_t scan_index = static_cast<std::size_t>(t) *
                                           static_cast<std::size_t>(o.scan_step) %
                                           sim->scans.size();
            const auto& scan = sim->scans[scan_index];
            const Eigen::Isometry3d start =
                pf ? global_start(rng, scan.true_pose)
                   : local_start(rng, scan.true_pose, o.max_m, o.max_deg);
            const PoseError s = pose_error(start, scan.true_pose);
            auto r = align::align(sim->reference, scan.cloud, start, m, o.align, ctx);
            if (!r) {
                std::fprintf(stderr, "bench_align_convergence: %s\n", r.error().message.c_str());
                return 1;
            }
            const PoseError e = pose_error(r->pose, scan.true_pose);
            const bool close = e.translation_m < 0.05 && e.rotation_deg < 1.0;
            success += r->converged && close;
            flagged += !r->converged;
            wrong += r->converged && !close;
            const PoseError de =
                determined_error(r->pose, scan.true_pose, sim->reference.origin, r->constraint);
            degenerate += r->degenerate;
            determined_right += r->degenerate && de.translation_m < 0.05 && de.rotation_deg < 1.0;
            times.push_back(r->time_ms);
            if (r->converged && close) {
                err_m.push_back(e.translation_m);
                err_deg.push_back(e.rotation_deg);
            }
            if (tsv)
                tsv << align::method_name(m) << '\t' << t << '\t' << scan_index << '\t'
                    << s.translation_m << '\t' << s.rotation_deg << '\t' << e.translation_m << '\t'
                    << e.rotation_deg << '\t' << r->converged << '\t' << r->degenerate << '\t'
                    << r->constraint.weak_directions << '\t' << r->constraint.information(0) << '\t'
                    << de.translation_m << '\t' << de.rotation_deg << '\t' << r->time_ms
                    << std::endl;
        }
        char bounds[64];
        std::snprintf(bounds, sizeof bounds, "up to %g m and %g deg", o.max_m, o.max_deg);
        std::printf(
            "| %s | %s | %d | %d (%.0f %%) | %d | %d (%d) | %d | %.1f cm, %.3f deg | %.0f (%.0f, "
            "%.0f) |\n",
            std::string(align::method_name(m)).c_str(),
            pf ? "x, y up to 2 m, yaw up to 45 deg" : bounds, o.trials, success,
            100.0 * success / o.trials, flagged, degenerate, determined_right, wrong,
            100 * percentile(err_m, 0.5), percentile(err_deg, 0.5), percentile(times, 0.5),
            percentile(times, 0.9), percentile(times, 1.0));
        std::fflush(stdout);
    }
    return 0;
}
