#pragma once
// What `mapdiff report` and `mapdiff render` read: the JSON that `mapdiff detect --report` writes,
// and the files it names (its "files" object: the output, the removed set, the references, the
// scan), all brought into the reference frame, relative to one display origin.

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mapdiff/core/change_result.hpp"

namespace mapdiff::cli {

// One set of points, e.g. the output's or the reference's, with what the result says of them.
struct ResultSide {
    std::vector<Eigen::Vector3f> points;  // reference frame, relative to LoadedResult::origin
    std::vector<std::uint8_t> change;     // 1: appeared (output) or disappeared (reference)
    std::vector<float> score;             // empty when the file has no score field
    std::vector<std::uint8_t> finite;     // 1 where the point is finite
    std::vector<std::uint8_t> truth;      // empty when no truth is known
    std::string truth_source;             // e.g. "change field of /x/scans/000000.ply"
    std::string file;
};

struct LoadedResult {
    std::filesystem::path source;  // the JSON
    nlohmann::json report;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // world = origin + point
    ResultSide output;     // the --output file's points (scan points, or core points)
    ResultSide reference;  // the --removed file's entries; else the reference points, no change
    bool has_removed = false;
    std::vector<Cluster> clusters;  // boxes relative to origin
};

struct TruthOptions {
    // Truth is the `change` field of the detect run's inputs (as `mapdiff simulate` writes them)
    // unless a file is given here, or none at all with `use` false.
    bool use = true;
    std::string scan_truth;       // a cloud whose `change` field is the output's truth
    std::string reference_truth;  // a cloud whose `change` field is the reference's truth
};

// Throws Failure naming the file at fault.
LoadedResult load_result(const std::filesystem::path& json, const TruthOptions& truth);

}  // namespace mapdiff::cli
