#include "mapdiff/methods/registry.hpp"

#include "mapdiff/core/transform.hpp"
#include "mapdiff/methods/c2c.hpp"
#include "mapdiff/methods/gmm_sdp.hpp"
#include "mapdiff/methods/m3c2.hpp"
#include "mapdiff/methods/ndt_traits.hpp"
#include "mapdiff/methods/occupancy.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/xor.hpp"

namespace mapdiff {

namespace {

// Adapts a method namespace to MethodDetector. Each trait names the method and its defaults.
struct C2CMethod {
    static constexpr bool kCropsPlatform = true;
    using Config = c2c::Config;
    using Model = c2c::Model;
    static constexpr const char* kName = "c2c";
    static Config defaults() { return {}; }
    static const auto& params() { return c2c::params(); }
    static std::string validate(const Config& c) { return c2c::validate(c); }
    static auto build(const PointCloud& r, const Config& c, const RunContext& x) {
        return c2c::build(r, c, x);
    }
    static auto detect(const Model& m, const PointCloud& s, const Config& c, const RunContext& x) {
        return c2c::detect(m, s, c, x);
    }
};

template <bool kOverlap>
struct XorMethod {
    static constexpr bool kCropsPlatform = true;
    using Config = xor_::Config;
    using Model = xor_::Model;
    static constexpr const char* kName = kOverlap ? "xor-overlap" : "xor";
    static Config defaults() {
        Config c;
        c.overlap = kOverlap;
        return c;
    }
    static const auto& params() { return xor_::params(); }
    static std::string validate(const Config& c) { return xor_::validate(c); }
    static auto build(const PointCloud& r, const Config& c, const RunContext& x) {
        return xor_::build(r, c, x);
    }
    static auto detect(const Model& m, const PointCloud& s, const Config& c, const RunContext& x) {
        return xor_::detect(m, s, c, x);
    }
};

struct M3C2Method {
    static constexpr bool kCropsPlatform = true;
    using Config = m3c2::Config;
    using Model = m3c2::Model;
    static constexpr const char* kName = "m3c2";
    static Config defaults() { return {}; }
    static const auto& params() { return m3c2::params(); }
    static std::string validate(const Config& c) { return m3c2::validate(c); }
    static auto build(const PointCloud& r, const Config& c, const RunContext& x) {
        return m3c2::build(r, c, x);
    }
    static auto detect(const Model& m, const PointCloud& s, const Config& c, const RunContext& x) {
        return m3c2::detect(m, s, c, x);
    }
    static auto detect_at(const Model& m,
                          const PointCloud& s,
                          const PointCloud& cores,
                          const Config& c,
                          const RunContext& x) {
        return m3c2::detect_at(m, s, cores, c, x);
    }
};

struct OccupancyMethod {
    using Config = occupancy::Config;
    using Model = occupancy::Model;
    static constexpr const char* kName = "occupancy";
    static constexpr bool kReadsFreeSpace = true;
    static Config defaults() { return {}; }
    static const auto& params() { return occupancy::params(); }
    static std::string validate(const Config& c) { return occupancy::validate(c); }
    static auto build(const PointCloud& r, const Config& c, const RunContext& x) {
        return occupancy::build(r, c, x);
    }
    static auto build_scans(std::span<const PointCloud> r, const Config& c, const RunContext& x) {
        return occupancy::build_scans(r, c, x);
    }
    static auto detect(const Model& m, const PointCloud& s, const Config& c, const RunContext& x) {
        return occupancy::detect(m, s, c, x);
    }
};

// The settings for platform.hpp's keys, of a method that takes them, and the rest.
template <class M>
std::pair<Settings, Settings> split_platform(const Settings& settings) {
    std::pair<Settings, Settings> out;
    for (const auto& kv : settings) {
        bool platform = false;
        if constexpr (requires { M::kCropsPlatform; })
            for (const auto& p : platform_crop_params()) platform = platform || p.key == kv.first;
        (platform ? out.first : out.second).push_back(kv);
    }
    return out;
}

template <class M>
MethodEntry entry(std::string summary, std::string source) {
    MethodEntry e;
    e.name = M::kName;
    e.summary = std::move(summary);
    e.source = std::move(source);
    e.defaults = MethodDetector<M>(M::defaults()).parameters();
    if constexpr (requires { M::kReadsFreeSpace; }) e.reads_free_space = M::kReadsFreeSpace;
    e.make = [](const Settings& settings) -> Expected<std::unique_ptr<Detector>> {
        const auto [platform, own] = split_platform<M>(settings);
        std::string platform_keys;
        if constexpr (requires { M::kCropsPlatform; })
            for (const auto& p : platform_crop_params())
                platform_keys.append(platform_keys.empty() ? "" : ", ").append(p.key);
        auto config = configure(M::params(), own, M::kName, M::defaults(), platform_keys);
        if (!config) return config.error();
        if (std::string problem = M::validate(*config); !problem.empty())
            return make_error(std::string("method ") + M::kName + ": " + problem);
        auto crop = configure(platform_crop_params(), platform, M::kName, PlatformCrop{});
        if (!crop) return crop.error();
        if (std::string problem = validate(*crop); !problem.empty())
            return make_error(std::string("method ") + M::kName + ": " + problem);
        return std::unique_ptr<Detector>(std::make_unique<MethodDetector<M>>(*config, *crop));
    };
    return e;
}

}  // namespace

std::string check_result(const ChangeResult& r, std::size_t reference_size, std::size_t scan_size) {
    // The scan side describes output_points when a method sets them, else the scan's points.
    const std::size_t size = r.output_points ? r.output_points->size() : scan_size;
    std::string n = std::to_string(size);
    n.append(r.output_points ? " output points" : " scan points");
    if (r.scan_change.size() != size || r.scan_score.size() != size)
        return "scan change/score sizes differ from the " + n;
    for (const Field& f : r.scan_fields)
        if (f.size() != size) return "extra field '" + f.name + "' has the wrong size";
    const std::size_t m = r.reference_points.empty() ? reference_size : r.reference_points.size();
    const std::size_t got = r.reference_change.size();
    if (got != 0 && got != m) return "reference change size differs from the reference";
    if (r.reference_score.size() != got || r.reference_observed.size() != got)
        return "reference change/score/observed sizes differ";
    return {};
}

const std::vector<MethodEntry>& method_registry() {
    static const std::vector<MethodEntry> registry{
        entry<C2CMethod>("cloud-to-cloud nearest-neighbour distance, thresholded",
                         "Girardeau-Montaut et al. 2005 (CloudCompare C2C)"),
        entry<XorMethod<false>>("occupied-voxel XOR", "baseline in Katsura et al. 2019"),
        entry<XorMethod<true>>("occupied-voxel XOR, matched against the 27 neighbouring voxels",
                               "baseline in Katsura et al. 2019"),
        entry<M3C2Method>("distance along local normals between two epochs, with a 95 % level "
                          "of detection, at core points",
                          "Lague, Brodu, Leroux 2013 (PDAL filters.m3c2, CloudCompare qM3C2)"),
        entry<ndt::SdpMethod>("3D-NDT spatial difference probability per scan point",
                              "Andreasson et al. 2007 (3D-NDT baseline of Katsura et al. 2019)"),
        entry<ndt::L2Method>("L2 distance between the scan's and the map's NDT cells",
                             "Saarinen et al. 2013 (NDT-OM), baseline in Katsura et al. 2019"),
        entry<ndt::ClassMethod>("ND voxels classified sphere/sheet/line, overlapping map voxels, "
                                "voting over sequences",
                                "Katsura et al. 2019"),
        entry<gmm_sdp::Method>("split-EM Gaussian mixture of the reference (MDL model selection), "
                               "spatial difference probability per scan point",
                               "Silva Filho, Drews-Jr, Botelho"),
        entry<OccupancyMethod>("occupancy map with ray-cast visibility, spherical Mahalanobis "
                               "distance for appearing and disappearing points",
                               "TRADR: Reliable Real-time Change Detection and Mapping for 3D "
                               "LiDARs (ETH Zurich)"),
        // New methods register here, one entry each.
    };
    return registry;
}

const MethodEntry* find_method(std::string_view name) {
    for (const auto& e : method_registry())
        if (e.name == name) return &e;
    return nullptr;
}

Expected<std::unique_ptr<Detector>> make_detector(std::string_view name, const Settings& settings) {
    const MethodEntry* e = find_method(name);
    if (!e) {
        std::string known;
        for (const auto& m : method_registry()) known += (known.empty() ? "" : ", ") + m.name;
        return make_error("unknown method '" + std::string(name) + "' (known: " + known + ")");
    }
    return e->make(settings);
}

std::string check_input(const PointCloud& cloud) {
    if (cloud.empty()) return "cloud is empty";
    if (std::string problem = check_consistency(cloud); !problem.empty()) return problem;
    if (count_nonfinite(cloud) == cloud.size()) return "cloud has no finite points";
    return {};
}

Expected<ChangeResult> detect_with_model(const Detector& detector,
                                         const Model& model,
                                         std::size_t reference_size,
                                         const PointCloud& scan,
                                         const Eigen::Isometry3d& scan_pose,
                                         const RunContext& ctx,
                                         const PointCloud* cores) {
    if (std::string p = check_input(scan); !p.empty()) return make_error("scan: " + p);
    if (cores)
        if (std::string p = check_input(*cores); !p.empty()) return make_error("cores: " + p);
    Stopwatch frame_clock;
    // A scan already in the reference frame is used as it is: copying 1M points and their fields
    // costs tens of milliseconds for nothing.
    const bool same_frame =
        scan_pose.matrix() == Eigen::Matrix4d::Identity() && scan.origin == model.origin;
    std::optional<PointCloud> moved;
    if (!same_frame) {
        moved = to_reference_frame(scan, scan_pose, model.origin);
    }
    const PointCloud& aligned = same_frame ? scan : *moved;
    std::optional<PointCloud> aligned_cores;
    if (cores) aligned_cores = transform_to_origin(*cores, scan_pose, model.origin);
    const double frame_ms = frame_clock.ms();

    // detect_at's errors name their own subject ("cores: ..." or "method X does not take...").
    auto result = aligned_cores ? detector.detect_at(model, aligned, *aligned_cores, ctx)
                                : detector.detect(model, aligned, ctx);
    if (!result) {
        std::string message(aligned_cores ? "" : "scan: ");
        message.append(result.error().message);
        return make_error(std::move(message));
    }
    const std::size_t m = reference_size ? reference_size : result->reference_change.size();
    if (std::string p = check_result(*result, m, scan.size()); !p.empty())
        return make_error(std::string(detector.name()) + " broke its contract: " + p);
    result->timings.insert(result->timings.begin(), {"frame", frame_ms});
    return result;
}

Expected<ChangeResult> detect_change(const Detector& detector,
                                     const PointCloud& reference,
                                     const PointCloud& scan,
                                     const Eigen::Isometry3d& scan_pose,
                                     const RunContext& ctx,
                                     const PointCloud* cores) {
    if (std::string p = check_input(reference); !p.empty()) return make_error("reference: " + p);
    if (std::string p = check_input(scan); !p.empty()) return make_error("scan: " + p);
    Stopwatch build_clock;
    auto model = detector.build(reference, ctx);
    if (!model) return make_error("reference: " + model.error().message);
    const double build_ms = build_clock.ms();
    auto result =
        detect_with_model(detector, **model, reference.size(), scan, scan_pose, ctx, cores);
    if (result) result->timings.insert(result->timings.begin() + 1, {"build", build_ms});
    return result;
}

}  // namespace mapdiff
