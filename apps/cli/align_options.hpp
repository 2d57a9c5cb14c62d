#pragma once
// Alignment options shared by `mapdiff align` and `detect --align`: --set key=value through
// AlignConfig's parameter table (mapdiff/align/params.hpp), and the alignment as JSON.

#include <nlohmann/json.hpp>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::cli {

// Settings applied over the defaults; an unknown key or bad value throws Failure.
align::AlignConfig align_config(const Settings& settings);
nlohmann::json alignment_json(const align::AlignResult& r, align::Method method);

}  // namespace mapdiff::cli
