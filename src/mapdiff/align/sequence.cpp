#include "mapdiff/align/sequence.hpp"

namespace mapdiff::align {

Expected<ScanAlignment> SequenceAligner::next(const PointCloud& scan,
                                              const Eigen::Isometry3d& given,
                                              const RunContext& ctx) {
    ScanAlignment out;
    out.start = cfg_.chain ? correction_ * given : given;
    auto r = align(reference_, scan, out.start, ctx);
    if (!r) return r.error();
    out.result = std::move(*r);
    const bool degenerate_ok =
        cfg_.allow_degenerate && out.result.remapped && only_degenerate(out.result);
    out.used = out.result.converged || degenerate_ok;
    if (out.used) {
        out.pose = out.result.pose;
        ++(out.result.converged ? counts_.converged : counts_.degenerate_used);
        if (cfg_.chain) correction_ = out.pose * given.inverse();
    } else {
        out.pose = out.start;
        ++counts_.fell_back;
        out.fallback =
            (only_degenerate(out.result) ? "the pose is not determined: " : "did not converge: ") +
            out.result.message;
    }
    return out;
}

}  // namespace mapdiff::align
