#pragma once
// The random-forest cluster classifier of the occupancy pipeline ("Reliable Real-time Change
// Detection and Mapping for 3D LiDARs", Section III-E), on XGBoost (Debian libxgboost-dev, its C
// API) in random-forest mode as XGBoost's documentation describes it: one boosting round that
// grows num_parallel_tree trees at once, each on a bootstrap-like row sample (subsample < 1)
// and a feature subset per split (colsample_bynode < 1), learning rate 1, so the model is the
// average of independent trees rather than a boosted sum.
//
// A model file is XGBoost's own JSON model (so XGBoost's tools can read it), with our metadata in
// its attributes: the feature names in order (must match occupancy_features.hpp's), the
// operating threshold on the score, the change-mapping evidence minimum chosen with it, and the
// detector settings the features were computed with.

#include <cstddef>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff::occupancy {

struct ForestConfig {
    int trees = 200;  // num_parallel_tree
    int max_depth = 8;
    double subsample = 0.632;       // rows per tree, as a bootstrap keeps about 63 %
    double colsample_bynode = 0.5;  // features tried per split
    double min_child_weight = 1.0;
    // Weight of a dynamic sample against a static one (XGBoost scale_pos_weight): dynamic
    // clusters are about 2 % of the plant scenes', so a forest left at 1 learns mostly the
    // static side.
    double pos_weight = 1.0;
    std::uint64_t seed = 1;
    int threads = 1;  // results do not depend on it (histogram method)
};

class Forest {
  public:
    Forest();
    ~Forest();
    Forest(Forest&&) noexcept;
    Forest& operator=(Forest&&) noexcept;

    // `features`: rows of `columns` values, row-major; `labels`: 1 dynamic, 0 static;
    // `weights`: one per row (finite, >= 0), or empty for all 1.
    static Expected<Forest> train(std::span<const float> features,
                                  std::size_t columns,
                                  std::span<const float> labels,
                                  std::span<const std::string> feature_names,
                                  const ForestConfig& config,
                                  std::span<const float> weights = {});
    // A missing, unreadable or foreign file, or one without our attributes, is an error naming it.
    static Expected<Forest> load(const std::filesystem::path& path);
    Expected<void> save(const std::filesystem::path& path) const;  // temporary file, then rename

    // Scores in [0, 1], one per row: the logistic of the trees' mean leaf value (XGBoost's
    // random-forest output for binary:logistic).
    Expected<std::vector<float>> predict(std::span<const float> features,
                                         std::size_t columns) const;

    std::size_t columns() const { return feature_names_.size(); }
    const std::vector<std::string>& feature_names() const { return feature_names_; }
    double threshold = 0.5;  // a cluster is dynamic when its score is at least this
    // Change mapping's evidence minimum (change_map::Config::evidence_min) the operating point
    // was chosen with; 0 (the paper's rule) in files from before it was recorded.
    double evidence_min = 0.0;
    // Change mapping's presence limit (change_map::Config::max_seen_in_place) chosen with it; 1
    // (off) in files from before it was recorded.
    double max_seen_in_place = 1.0;
    // The detector settings its features were computed with (occupancy::feature_settings);
    // empty in files from before they were recorded.
    std::string trained_with;

  private:
    struct Booster;
    std::unique_ptr<Booster> booster_;
    std::vector<std::string> feature_names_;
};

}  // namespace mapdiff::occupancy
