#include "report.hpp"

namespace mapdiff::cli {

nlohmann::json parameters_json(const std::vector<ParamInfo>& params) {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& p : params) {
        if (p.type == "float")
            out[p.key] = std::stod(p.value);
        else if (p.type == "int")
            out[p.key] = std::stoi(p.value);
        else if (p.type == "bool")
            out[p.key] = p.value == "true";
        else
            out[p.key] = p.value;
    }
    return out;
}

nlohmann::json detection_report(const Detector& detector,
                                const PointCloud& reference,
                                const PointCloud& scan,
                                const ChangeResult& result) {
    nlohmann::json r;
    r["method"] = detector.name();
    r["parameters"] = parameters_json(detector.parameters());
    if (!result.derived.empty()) {
        nlohmann::json derived = nlohmann::json::object();
        for (const auto& [key, value] : result.derived) derived[key] = value;
        r["derived"] = derived;
    }
    r["reference_points"] = reference.size();
    r["scan_points"] = scan.size();
    r["scan_nonfinite_points"] = count_nonfinite(scan);
    r["scan_changed"] = result.scan_changed_count();
    if (result.output_points) r["output_points"] = result.output_points->size();
    if (!result.reference_change.empty()) {
        std::size_t observed = 0;
        for (auto v : result.reference_observed) observed += v;
        r["reference_entries"] = result.reference_change.size();
        r["reference_entries_are"] = result.reference_points.empty() ? "points" : "voxel centres";
        r["reference_observed"] = observed;
        r["reference_changed"] = result.reference_changed_count();
    }
    nlohmann::json clusters = nlohmann::json::array();
    for (const Cluster& c : result.clusters)
        clusters.push_back({{"id", c.id},
                            {"direction", c.appeared ? "appearing" : "disappearing"},
                            {"appeared", c.appeared},
                            {"dynamic", c.dynamic},
                            {"points", c.num_points},
                            {"score", c.score},
                            {"box_min", {c.box_min.x(), c.box_min.y(), c.box_min.z()}},
                            {"box_max", {c.box_max.x(), c.box_max.y(), c.box_max.z()}}});
    r["clusters"] = clusters;
    nlohmann::json timings = nlohmann::json::object();
    double total = 0;
    for (const StageTime& t : result.timings) {
        timings[t.stage] = t.ms;
        total += t.ms;
    }
    timings["total"] = total;
    r["timings_ms"] = timings;
    return r;
}

void print_summary(std::FILE* out, const nlohmann::json& r) {
    const bool at_outputs = r.contains("output_points");  // e.g. m3c2's core points
    std::fprintf(out, "%s: %zu of %zu %s", r["method"].get<std::string>().c_str(),
                 r["scan_changed"].get<std::size_t>(),
                 r[at_outputs ? "output_points" : "scan_points"].get<std::size_t>(),
                 at_outputs ? "output points changed" : "scan points new");
    if (r.contains("reference_changed"))
        std::fprintf(out, "; %zu of %zu reference %s gone (%zu observed)",
                     r["reference_changed"].get<std::size_t>(),
                     r["reference_entries"].get<std::size_t>(),
                     r["reference_entries_are"].get<std::string>().c_str(),
                     r["reference_observed"].get<std::size_t>());
    if (r.contains("derived"))
        for (const auto& [key, value] : r["derived"].items())
            std::fprintf(out, "; %s %.4g", key.c_str(), value.get<double>());
    std::fprintf(out, "; %.1f ms\n", r["timings_ms"]["total"].get<double>());
}

}  // namespace mapdiff::cli
