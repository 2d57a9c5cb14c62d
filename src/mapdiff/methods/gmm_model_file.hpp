#pragma once
// gmm-sdp, the model file: building the mixture is the expensive step, so `detect --save-model`
// writes it and `detect --model` reads it back instead of the reference. Text, one item a line,
// every double with 17 significant digits (a round trip is exact):
//
//     mapdiff-gmm-model 5
//     voxel_size_m V / tile_size_m T / max_points N / min_sigma_m S / max_components K /
//     split_attempts A / split_by_mass M / max_em_iterations I / em_tolerance T  (the build
//     settings, one a line) reference_sensor S / veil_filter F / veil_grow G / veil_angle_deg A /
//     min_range_m R
//     (S 1: the reference's sensor was known, so the filters of its points shaped the fit)
//     origin X Y Z reference_points N / em_points N / tiles N / cost C / log_likelihood L /
//     em_iterations I components K W MX MY MZ CXX CXY CXZ CYY CYZ CZZ            (K lines: weight,
//     mean, covariance) view N SX SY SZ A                (N rays of the reference's known sensor
//     at S, field_of_view's angle A; 0: none) then N lines UX UY UZ (unit directions, floats
//     to 9 digits: exact) end
//
// Version 2 files (no filter lines) are still read, as built with no known sensor; version 3
// files (no view) as without the reference's rays, so `field_of_view` has nothing to test;
// version 4 files (no split_by_mass line) as built by the per-point gap, split_by_mass false.
//
// Loading checks every line (keys in this order, numbers finite, weights positive and summing to
// 1, covariances positive definite) and reports the first problem as "FILE: line N: ...". The
// reference points are not stored, so a loaded model has no reference side.

#include <filesystem>
#include <string>
#include <string_view>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/methods/gmm_sdp.hpp"

namespace mapdiff::gmm {

// 2: tile_size_m and tiles; 3: the reference's filters; 4: its rays (field_of_view); 5:
// split_by_mass.
inline constexpr int kModelVersion = 5;
inline constexpr double kMaxComponents = 1 << 26;  // per model, summed over its tiles

std::string serialize(const gmm_sdp::Model& model);
Expected<gmm_sdp::Model> deserialize(std::string_view text, const std::string& name);
// Written to PATH.tmp, then renamed: a failure leaves no partial file.
Expected<void> save_model(const std::filesystem::path& path, const gmm_sdp::Model& model);
Expected<gmm_sdp::Model> load_model(const std::filesystem::path& path);

}  // namespace mapdiff::gmm
