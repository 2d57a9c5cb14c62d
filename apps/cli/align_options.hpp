#pragma once
// Alignment options shared by `mapdiff align` and `detect --align`: the parameter table of
// AlignConfig for --set key=value, and the alignment as JSON.

#include <nlohmann/json.hpp>
#include <vector>

#include "mapdiff/align/align.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::cli {

const std::vector<Param<align::AlignConfig>>& align_params();
// Settings applied over the defaults; an unknown key or bad value throws Failure.
align::AlignConfig align_config(const Settings& settings);
nlohmann::json alignment_json(const align::AlignResult& r, align::Method method);

}  // namespace mapdiff::cli
