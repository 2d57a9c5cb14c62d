#pragma once
// Aligning the scans of a sequence one by one to a reference prepared once, as `mapdiff
// sequence --align`, `mapdiff bench --align` and the bindings' Sequence do. Each scan starts from
// its given pose (from the localiser: --poses, a bag's pose topic). A converged alignment is
// used; a degenerate one (remapped: aligned in the directions the scan determines, the others
// kept) only with allow_degenerate; anything else falls back to the given pose and says why.
//
// Chaining (optional) learns an error the localiser keeps for a while (an offset, a slow drift):
// the correction of the last converged alignment, a position offset dt = t_aligned - t_given and
// a rotation dR = R_aligned R_given^T about the sensor (the form of a localisation error), is
// applied to the next given pose before aligning it. Only converged alignments update it: a
// degenerate one may slide along its weak directions, and chaining would carry that on. A scan
// that falls back resets it (and is detected in its given pose). For errors drawn anew per scan
// it makes the start worse (the difference of two errors), so it is off by default.

#include <string>

#include "mapdiff/align/align.hpp"

namespace mapdiff::align {

struct SequenceAlignConfig {
    bool allow_degenerate = false;  // use a degenerate (remapped) pose instead of falling back
    bool chain = false;             // start each scan from the last correction (see above)
};

struct ScanAlignment {
    AlignResult result;                                       // the alignment itself
    Eigen::Isometry3d start = Eigen::Isometry3d::Identity();  // where it started
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();   // the pose to detect with
    bool used = false;     // pose is result.pose (else start: the fallback)
    std::string fallback;  // when not used: why, one line
};

// How a sequence's alignments went, for summaries.
struct AlignmentCounts {
    int converged = 0;        // converged, used
    int degenerate_used = 0;  // degenerate, used remapped (allow_degenerate)
    int fell_back = 0;        // not used: detected in the starting pose
};

class SequenceAligner {
  public:
    SequenceAligner(PreparedReference reference, const SequenceAlignConfig& cfg)
        : reference_(std::move(reference)), cfg_(cfg) {}

    // The next scan (in its own frame) with its given pose (scan -> world). Errors are the
    // aligner's bad-input errors (a scan without finite points).
    Expected<ScanAlignment> next(const PointCloud& scan,
                                 const Eigen::Isometry3d& given,
                                 const RunContext& ctx);

    const AlignmentCounts& counts() const { return counts_; }
    const PreparedReference& reference() const { return reference_; }
    const SequenceAlignConfig& config() const { return cfg_; }

  private:
    PreparedReference reference_;
    SequenceAlignConfig cfg_;
    // Chaining only: the last converged alignment's position offset and rotation (see above).
    Eigen::Vector3d offset_m_ = Eigen::Vector3d::Zero();
    Eigen::Matrix3d rotation_ = Eigen::Matrix3d::Identity();
    AlignmentCounts counts_;
};

}  // namespace mapdiff::align
