#pragma once
// The page `mapdiff report` writes: web/report_template.html with, inlined, the viewer script
// (three.js and web/report.js, bundled at build time) and one data block per result. Positions,
// indices and scores travel as base64 of little-endian Float32 / Uint32 arrays, not as number text.

#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <string_view>

#include "result_files.hpp"

namespace mapdiff::cli {

struct PageConfig {
    // Points shown per result, all layers together; changed points are kept first
    // (view::display_quota), the rest thinned evenly by index.
    std::size_t max_points = 1'000'000;
    std::size_t curve_points = 400;  // PR / ROC points drawn per curve
};

// One result's data block (the JSON inside the page; the tests read it back).
nlohmann::json result_data(const LoadedResult& result, const PageConfig& cfg);

// Throws Failure when this build has no viewer (node or web/node_modules missing at build time).
std::string report_html(std::span<const LoadedResult> results, const PageConfig& cfg);

std::string base64(std::string_view bytes);

}  // namespace mapdiff::cli
