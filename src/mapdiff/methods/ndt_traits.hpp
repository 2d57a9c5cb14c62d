#pragma once
// The registry traits (see MethodDetector) of ndt-sdp, ndt-l2 and ndt-class, kept next to the
// methods so that registry.cpp needs one include and one line per method.

#include "mapdiff/methods/ndt_class.hpp"
#include "mapdiff/methods/ndt_l2.hpp"
#include "mapdiff/methods/ndt_sdp.hpp"

namespace mapdiff::ndt {

template <class Cfg, class Mdl, auto& kParams, auto kValidate, auto kBuild, auto kDetect>
struct Traits {
    static constexpr bool kCropsPlatform = true;  // platform.hpp
    using Config = Cfg;
    using Model = Mdl;
    static Config defaults() { return {}; }
    static const auto& params() { return kParams(); }
    static std::string validate(const Config& c) { return kValidate(c); }
    static auto build(const PointCloud& r, const Config& c, const RunContext& x) {
        return kBuild(r, c, x);
    }
    static auto detect(const Model& m, const PointCloud& s, const Config& c, const RunContext& x) {
        return kDetect(m, s, c, x);
    }
    static Expected<void> save_model(const std::filesystem::path& path, const Model& m) {
        return ndt::save_model(path, m);
    }
    // A file built with other grid parameters would silently change what the config means.
    static Expected<Model> load_model(const std::filesystem::path& path, const Config& c) {
        auto m = ndt::load_model(path);
        if (!m) return m;
        bool overlap = false;
        if constexpr (requires { c.overlap; }) overlap = c.overlap;
        if (m->voxel_size_m != c.voxel_size_m || m->min_points != c.min_points ||
            m->min_eigen_ratio != c.min_eigen_ratio || m->overlapped != overlap) {
            std::string message = path.string();
            message.append(": model built with voxel_size_m=")
                .append(std::to_string(m->voxel_size_m))
                .append(" min_points=")
                .append(std::to_string(m->min_points))
                .append(" min_eigen_ratio=")
                .append(std::to_string(m->min_eigen_ratio))
                .append(m->overlapped ? " overlap=true" : " overlap=false")
                .append(", which the method's parameters do not match (set them the same)");
            return make_error(std::move(message));
        }
        return m;
    }
    static Eigen::Vector3d origin(const Model& m) { return m.origin; }
};

struct SdpMethod : Traits<ndt_sdp::Config,
                          ndt_sdp::Model,
                          ndt_sdp::params,
                          ndt_sdp::validate,
                          ndt_sdp::build,
                          ndt_sdp::detect> {
    static constexpr const char* kName = "ndt-sdp";
};
struct L2Method : Traits<ndt_l2::Config,
                         ndt_l2::Model,
                         ndt_l2::params,
                         ndt_l2::validate,
                         ndt_l2::build,
                         ndt_l2::detect> {
    static constexpr const char* kName = "ndt-l2";
};
struct ClassMethod : Traits<ndt_class::Config,
                            ndt_class::Model,
                            ndt_class::params,
                            ndt_class::validate,
                            ndt_class::build,
                            ndt_class::detect> {
    static constexpr const char* kName = "ndt-class";
};

}  // namespace mapdiff::ndt
