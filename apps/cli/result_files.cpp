#include "result_files.hpp"

#include <cmath>

#include "common.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::cli {

namespace fs = std::filesystem;

namespace {

nlohmann::json read_report(const fs::path& path) {
    auto text = io::read_file(path);
    if (!text) throw Failure(text.error().message);
    nlohmann::json j = nlohmann::json::parse(*text, nullptr, false);
    if (j.is_discarded() || !j.is_object())
        throw Failure(path.string() + ": not JSON (expected the file of mapdiff detect --report)");
    if (!j.contains("files") || !j["files"].contains("output"))
        throw Failure(path.string() +
                      ": no \"files\" object naming the output (written by mapdiff detect "
                      "--report; rerun detect with this version)");
    return j;
}

Eigen::Isometry3d read_pose(const nlohmann::json& report, const fs::path& source) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    if (!report.contains("scan_pose")) return pose;
    const auto& rows = report["scan_pose"];
    if (!rows.is_array() || rows.size() != 4)
        throw Failure(source.string() + ": scan_pose is not 4 rows of 4");
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) pose(r, c) = rows[r][c].get<double>();
    return pose;
}

template <class T>
std::vector<T> field_values(const PointCloud& cloud, const char* name) {
    std::vector<T> out;
    if (const Field* f = cloud.field(name)) {
        out.resize(cloud.size());
        for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<T>(f->get(i));
    }
    return out;
}

ResultSide side_from(const PointCloud& cloud, const fs::path& file, const Eigen::Vector3d& origin) {
    ResultSide s;
    s.file = file.string();
    s.points.resize(cloud.size());
    s.finite.resize(cloud.size());
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        s.points[i] = (cloud.world(i) - origin).cast<float>();
        s.finite[i] = is_finite(cloud.points[i]);
    }
    s.change = field_values<std::uint8_t>(cloud, "change");
    for (auto& c : s.change) c = c != 0;
    s.score = field_values<float>(cloud, "score");
    return s;
}

// The `change` field of `file` as truth for `side`, when it has one of the right size.
void attach_truth(ResultSide& side, const fs::path& file, bool required) {
    const PointCloud cloud = load_cloud(file);
    const Field* f = cloud.field("change");
    if (!f || cloud.size() != side.points.size()) {
        if (required)
            throw Failure(file.string() + ": " +
                          (f ? "has " + std::to_string(cloud.size()) + " points, the result " +
                                   std::to_string(side.points.size())
                             : std::string("no change field to use as truth")));
        return;
    }
    side.truth = field_values<std::uint8_t>(cloud, "change");
    for (auto& t : side.truth) t = t != 0;
    side.truth_source = "change field of " + file.string();
}

std::vector<Cluster> read_clusters(const nlohmann::json& report, const Eigen::Vector3d& shift) {
    std::vector<Cluster> out;
    if (!report.contains("clusters")) return out;
    for (const auto& c : report["clusters"]) {
        Cluster k;
        k.id = c.value("id", 0u);
        k.appeared = c.value("appeared", true);
        k.num_points = c.value("points", 0u);
        k.score = c.value("score", 0.0f);
        for (int a = 0; a < 3; ++a) {
            k.box_min[a] = static_cast<float>(c["box_min"][a].get<double>() + shift[a]);
            k.box_max[a] = static_cast<float>(c["box_max"][a].get<double>() + shift[a]);
        }
        out.push_back(k);
    }
    return out;
}

}  // namespace

LoadedResult load_result(const fs::path& json, const TruthOptions& truth) {
    LoadedResult r;
    r.source = json;
    r.report = read_report(json);
    const auto& files = r.report["files"];
    const Eigen::Isometry3d pose = read_pose(r.report, json);

    // The reference side: the --removed file, else the first reference, else none (--model).
    std::string reference_file;
    if (files.contains("removed")) {
        reference_file = files["removed"].get<std::string>();
        r.has_removed = true;
    } else if (files.contains("references") && !files["references"].empty()) {
        reference_file = files["references"][0].get<std::string>();
    }
    PointCloud reference;
    if (!reference_file.empty()) reference = load_cloud(reference_file);

    const std::string output_file = files["output"].get<std::string>();
    PointCloud output = load_cloud(output_file);
    // The output is in the scan's own frame unless the method reported at other points, which are
    // in the reference frame already (DESIGN.md, --output).
    if (!r.report.contains("output_points")) output = transformed(output, pose);

    r.origin = reference.empty() ? output.origin : reference.origin;
    r.output = side_from(output, output_file, r.origin);
    if (r.output.change.empty()) throw Failure(output_file + ": no change field");
    r.reference = side_from(reference, reference_file, r.origin);
    if (!r.has_removed) r.reference.change.assign(r.reference.points.size(), 0);
    // Cluster boxes are in the reference's frame, relative to its origin.
    r.clusters = read_clusters(r.report, reference.origin - r.origin);

    if (!truth.use) return r;
    if (!truth.scan_truth.empty())
        attach_truth(r.output, truth.scan_truth, true);
    else if (files.contains("scan") && !r.report.contains("output_points"))
        attach_truth(r.output, files["scan"].get<std::string>(), false);
    if (!truth.reference_truth.empty())
        attach_truth(r.reference, truth.reference_truth, true);
    else if (r.has_removed && files.contains("references") && files["references"].size() == 1)
        attach_truth(r.reference, files["references"][0].get<std::string>(), false);
    return r;
}

}  // namespace mapdiff::cli
