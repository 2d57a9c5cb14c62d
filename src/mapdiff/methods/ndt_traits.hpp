#pragma once
// The registry traits (see MethodDetector) of ndt-sdp, ndt-l2 and ndt-class, kept next to the
// methods so that registry.cpp needs one include and one line per method.

#include "mapdiff/methods/ndt_class.hpp"
#include "mapdiff/methods/ndt_l2.hpp"
#include "mapdiff/methods/ndt_sdp.hpp"

namespace mapdiff::ndt {

template <class Cfg, class Mdl, auto& kParams, auto kValidate, auto kBuild, auto kDetect>
struct Traits {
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
