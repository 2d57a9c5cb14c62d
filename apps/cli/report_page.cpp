#include "report_page.hpp"

#include <algorithm>
#include <bit>
#include <cmath>

#include "common.hpp"
#include "mapdiff/eval/curves.hpp"
#include "mapdiff/eval/metrics.hpp"
#include "mapdiff/view/display_sample.hpp"

namespace mapdiff::cli {

namespace assets {
std::string_view report_template_html();
std::string_view report_viewer_js();
}  // namespace assets

namespace {

static_assert(std::endian::native == std::endian::little,
              "the page decodes Float32Array / Uint32Array in the machine's order");

template <class T>
std::string base64_of(const std::vector<T>& v) {
    return base64({reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T)});
}

// The layers of the viewer, in drawing order; `changed` layers are kept first when thinning.
struct LayerSpec {
    const char* key;
    const char* label;
    const char* colour;
    bool visible;
    bool output_side;  // from the output points, else from the reference entries
    bool changed;
};
constexpr LayerSpec kLayers[] = {
    {"reference", "reference", "#9a9a9a", true, false, false},
    {"scan", "scan, unchanged", "#5b8fd9", false, true, false},
    {"disappeared", "disappeared", "#e0413a", true, false, true},
    {"appeared", "appeared", "#39c45a", true, true, true},
};

// Indices of the finite points of `side` whose change flag equals `changed`.
std::vector<std::size_t> members(const ResultSide& side, bool changed) {
    std::vector<std::size_t> out;
    for (std::size_t i = 0; i < side.points.size(); ++i)
        if (side.finite[i] && (side.change[i] != 0) == changed) out.push_back(i);
    return out;
}

nlohmann::json layer_json(const LayerSpec& spec,
                          const ResultSide& side,
                          const std::vector<std::size_t>& all,
                          std::size_t quota) {
    std::vector<float> xyz, score;
    std::vector<std::uint32_t> index;
    for (std::uint32_t k : view::even_indices(all.size(), quota)) {
        const std::size_t i = all[k];
        xyz.insert(xyz.end(), {side.points[i].x(), side.points[i].y(), side.points[i].z()});
        index.push_back(static_cast<std::uint32_t>(i));
        if (!side.score.empty()) score.push_back(side.score[i]);
    }
    nlohmann::json j{
        {"key", spec.key},         {"label", spec.label},         {"colour", spec.colour},
        {"visible", spec.visible}, {"total", all.size()},         {"shown", index.size()},
        {"file", side.file},       {"positions", base64_of(xyz)}, {"indices", base64_of(index)}};
    j["scores"] = side.score.empty() ? nlohmann::json() : nlohmann::json(base64_of(score));
    return j;
}

nlohmann::json metrics_json(const Metrics& m) {
    nlohmann::json j = nlohmann::json::object();
    for (const auto& [name, value] : metrics_table(m)) j[name] = value;  // NaN dumps as null
    return j;
}

// Metrics and, when there are scores, the PR / ROC curves of one side against its truth.
nlohmann::json evaluation_json(const ResultSide& side, const PageConfig& cfg) {
    nlohmann::json j{{"truth", side.truth_source}};
    auto c = confusion(side.change, side.truth, side.finite);
    if (!c) throw Failure(c.error().message);
    j["metrics"] = metrics_json(metrics(*c));
    if (side.score.empty()) return j;
    auto curve = sweep(side.score, side.truth, side.finite, cfg.curve_points);
    if (!curve) throw Failure(curve.error().message);
    nlohmann::json pr = nlohmann::json::array(), roc = nlohmann::json::array();
    for (const CurvePoint& p : *curve) {
        pr.push_back({p.recall, p.precision});
        roc.push_back({p.fpr, p.tpr});
    }
    j["pr"] = pr;
    j["roc"] = roc;
    j["average_precision"] = *average_precision(side.score, side.truth, side.finite);
    j["roc_auc"] = *roc_auc(side.score, side.truth, side.finite);
    return j;
}

std::string result_name(const LoadedResult& r) {
    std::string name = r.report.value("method", std::string("result"));
    if (r.report.contains("files") && r.report["files"].contains("scan"))
        name.append(" on ").append(
            std::filesystem::path(r.report["files"]["scan"].get<std::string>())
                .filename()
                .string());
    return name;
}

// The template with each key replaced by its value; every key must occur exactly once. Keys are
// found in the template only, never in the values put in.
std::string fill_template(std::string_view text,
                          std::vector<std::pair<std::string_view, std::string>> values) {
    std::vector<std::pair<std::size_t, std::size_t>> at;  // (position in text, value index)
    for (std::size_t k = 0; k < values.size(); ++k) {
        const std::size_t pos = text.find(values[k].first);
        if (pos == std::string::npos || text.find(values[k].first, pos + 1) != std::string::npos)
            throw Failure("report template: " + std::string(values[k].first) +
                          " must occur once (web/report_template.html)");
        at.emplace_back(pos, k);
    }
    std::sort(at.begin(), at.end());
    std::string out;
    std::size_t from = 0;
    for (const auto& [pos, k] : at) {
        out.append(text.substr(from, pos - from)).append(values[k].second);
        from = pos + values[k].first.size();
    }
    out.append(text.substr(from));
    return out;
}

// Text inside <script> ends at the first "</script": escape it where JSON or JS could hold it
// (in strings only, where "<\/" and "\u003c" mean the same).
std::string script_safe_json(const nlohmann::json& j) {
    const std::string text = j.dump();
    std::string out;
    out.reserve(text.size());
    for (char ch : text) {
        if (ch == '<')
            out.append("\\u003c");
        else
            out.push_back(ch);
    }
    return out;
}
std::string script_safe_js(std::string_view js) {
    std::string out(js);
    for (std::size_t at = out.find("</script"); at != std::string::npos;
         at = out.find("</script", at + 2))
        out.replace(at, 2, "<\\/");
    return out;
}

}  // namespace

std::string base64(std::string_view bytes) {
    static constexpr char kDigits[] =
        "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    std::string out;
    out.reserve((bytes.size() + 2) / 3 * 4);
    for (std::size_t i = 0; i < bytes.size(); i += 3) {
        const std::size_t n = std::min<std::size_t>(3, bytes.size() - i);
        std::uint32_t v = 0;
        for (std::size_t k = 0; k < 3; ++k)
            v = (v << 8) | (k < n ? static_cast<unsigned char>(bytes[i + k]) : 0u);
        for (std::size_t k = 0; k < 4; ++k)
            out.push_back(k <= n ? kDigits[(v >> (18 - 6 * k)) & 63] : '=');
    }
    return out;
}

nlohmann::json result_data(const LoadedResult& r, const PageConfig& cfg) {
    std::vector<std::vector<std::size_t>> all;
    std::vector<view::LayerSize> sizes;
    for (const LayerSpec& spec : kLayers) {
        all.push_back(members(spec.output_side ? r.output : r.reference, spec.changed));
        sizes.push_back({all.back().size(), spec.changed});
    }
    const std::vector<std::size_t> quota = view::display_quota(sizes, cfg.max_points);
    nlohmann::json layers = nlohmann::json::array();
    for (std::size_t k = 0; k < std::size(kLayers); ++k)
        layers.push_back(layer_json(kLayers[k], kLayers[k].output_side ? r.output : r.reference,
                                    all[k], quota[k]));
    nlohmann::json clusters = nlohmann::json::array();
    for (const Cluster& c : r.clusters)
        clusters.push_back({{"id", c.id},
                            {"appeared", c.appeared},
                            {"points", c.num_points},
                            {"score", c.score},
                            {"box_min", {c.box_min.x(), c.box_min.y(), c.box_min.z()}},
                            {"box_max", {c.box_max.x(), c.box_max.y(), c.box_max.z()}}});
    nlohmann::json j{{"name", result_name(r)},
                     {"source", r.source.string()},
                     {"origin", {r.origin.x(), r.origin.y(), r.origin.z()}},
                     {"max_points", cfg.max_points},
                     {"layers", layers},
                     {"clusters", clusters},
                     {"report", r.report}};
    j["has_removed"] = r.has_removed;
    nlohmann::json evaluation = nlohmann::json::object();
    if (!r.output.truth.empty()) evaluation["new_points"] = evaluation_json(r.output, cfg);
    if (!r.reference.truth.empty()) evaluation["gone_points"] = evaluation_json(r.reference, cfg);
    j["evaluation"] = evaluation;
    return j;
}

std::string report_html(std::span<const LoadedResult> results, const PageConfig& cfg) {
    if (assets::report_viewer_js().empty())
        throw Failure(
            "report: this mapdiff was built without the viewer (it needs node and `npm ci` in "
            "web/ at build time: run scripts/setup.sh, then reconfigure)");
    nlohmann::json data{{"generator", "mapdiff report"}, {"results", nlohmann::json::array()}};
    for (const LoadedResult& r : results) data["results"].push_back(result_data(r, cfg));
    std::string title = results.size() == 1 ? result_name(results[0]) : "mapdiff report";
    for (auto& ch : title)
        if (ch == '<' || ch == '>' || ch == '&') ch = '_';
    return fill_template(assets::report_template_html(),
                         {{"{{MAPDIFF_TITLE}}", title},
                          {"{{MAPDIFF_DATA}}", script_safe_json(data)},
                          {"{{MAPDIFF_VIEWER}}", script_safe_js(assets::report_viewer_js())}});
}

}  // namespace mapdiff::cli
