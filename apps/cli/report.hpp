#pragma once

#include <cstdio>
#include <nlohmann/json.hpp>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/methods/detector.hpp"

namespace mapdiff::cli {

nlohmann::json parameters_json(const std::vector<ParamInfo>& params);
// The --report document: method, parameters used, counts, clusters, timings per stage in ms.
nlohmann::json detection_report(const Detector& detector,
                                const PointCloud& reference,
                                const PointCloud& scan,
                                const ChangeResult& result);
// One human line per direction on `out`.
void print_summary(std::FILE* out, const nlohmann::json& report);

}  // namespace mapdiff::cli
