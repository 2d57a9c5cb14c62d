#include "mapdiff/align/sequence_aligner.hpp"

namespace mapdiff::align {

Expected<ScanAlignment> SequenceAligner::next(const PointCloud& scan,
                                              const Eigen::Isometry3d& given,
                                              const RunContext& ctx) {
    ScanAlignment out;
    out.start = given;
    if (cfg_.chain) {
        out.start.linear() = rotation_ * given.linear();
        out.start.translation() = given.translation() + offset_m_;
    }
    auto r = align(reference_, scan, out.start, ctx);
    if (!r) return r.error();
    out.result = std::move(*r);
    const bool degenerate_ok =
        cfg_.allow_degenerate && out.result.remapped && only_degenerate(out.result);
    out.used = out.result.converged || degenerate_ok;
    if (out.used) {
        out.pose = out.result.pose;
        ++(out.result.converged ? counts_.converged : counts_.degenerate_used);
    } else {
        out.pose = given;
        ++counts_.fell_back;
        out.fallback =
            (only_degenerate(out.result) ? "the pose is not determined: " : "did not converge: ") +
            out.result.message;
    }
    if (out.result.converged) {
        offset_m_ = out.pose.translation() - given.translation();
        rotation_ = out.pose.linear() * given.linear().transpose();
    } else if (!out.used) {
        offset_m_.setZero();
        rotation_.setIdentity();
    }
    return out;
}

}  // namespace mapdiff::align
