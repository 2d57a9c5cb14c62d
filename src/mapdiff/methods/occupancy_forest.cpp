#include "mapdiff/methods/occupancy_forest.hpp"

#include <xgboost/c_api.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <optional>
#include <sstream>

namespace mapdiff::occupancy {

namespace {

constexpr const char* kFeaturesKey = "mapdiff_features";
constexpr const char* kThresholdKey = "mapdiff_threshold";
constexpr const char* kTrainedWithKey = "mapdiff_trained_with";
constexpr const char* kEvidenceKey = "mapdiff_evidence";
constexpr const char* kInPlaceKey = "mapdiff_max_seen_in_place";

Error xgb_error(const std::string& what) {
    std::string m(what);
    m.append(": ").append(XGBGetLastError());
    return make_error(std::move(m));
}

// A DMatrix freed on scope exit.
struct Matrix {
    DMatrixHandle h = nullptr;
    ~Matrix() {
        if (h) XGDMatrixFree(h);
    }
};

Expected<void> make_matrix(Matrix& m, std::span<const float> x, std::size_t columns) {
    if (columns == 0 || x.size() % columns != 0)
        return make_error("forest: feature rows are not a whole number of columns");
    const auto rows = static_cast<bst_ulong>(x.size() / columns);
    if (XGDMatrixCreateFromMat(x.data(), rows, static_cast<bst_ulong>(columns),
                               std::numeric_limits<float>::quiet_NaN(), &m.h) != 0)
        return xgb_error("forest: feature matrix");
    return {};
}

std::string join(const std::vector<std::string>& v) {
    std::string out;
    for (const auto& s : v) {
        if (!out.empty()) out += ',';
        out += s;
    }
    return out;
}

std::vector<std::string> split(const std::string& s) {
    std::vector<std::string> out;
    std::stringstream in(s);
    for (std::string item; std::getline(in, item, ',');) out.push_back(item);
    return out;
}

}  // namespace

struct Forest::Booster {
    BoosterHandle h = nullptr;
    ~Booster() {
        if (h) XGBoosterFree(h);
    }
};

Forest::Forest() = default;
Forest::~Forest() = default;
Forest::Forest(Forest&&) noexcept = default;
Forest& Forest::operator=(Forest&&) noexcept = default;

Expected<Forest> Forest::train(std::span<const float> features,
                               std::size_t columns,
                               std::span<const float> labels,
                               std::span<const std::string> feature_names,
                               const ForestConfig& c,
                               std::span<const float> weights) {
    if (feature_names.size() != columns)
        return make_error("forest: one feature name per column needed");
    Matrix m;
    if (auto ok = make_matrix(m, features, columns); !ok) return ok.error();
    if (labels.size() * columns != features.size())
        return make_error("forest: one label per feature row needed");
    if (labels.empty()) return make_error("forest: no training samples");
    if (XGDMatrixSetFloatInfo(m.h, "label", labels.data(), static_cast<bst_ulong>(labels.size())))
        return xgb_error("forest: labels");
    if (!weights.empty()) {
        if (weights.size() != labels.size())
            return make_error("forest: one weight per feature row needed");
        for (float w : weights)
            if (!(w >= 0.0f) || !std::isfinite(w))
                return make_error("forest: sample weights must be finite and >= 0");
        if (XGDMatrixSetFloatInfo(m.h, "weight", weights.data(),
                                  static_cast<bst_ulong>(weights.size())))
            return xgb_error("forest: weights");
    }
    Forest f;
    f.booster_ = std::make_unique<Booster>();
    if (XGBoosterCreate(&m.h, 1, &f.booster_->h) != 0) return xgb_error("forest: booster");
    const std::vector<std::pair<std::string, std::string>> params{
        {"booster", "gbtree"},
        {"objective", "binary:logistic"},
        {"tree_method", "hist"},
        {"num_parallel_tree", std::to_string(c.trees)},
        {"max_depth", std::to_string(c.max_depth)},
        {"subsample", std::to_string(c.subsample)},
        {"colsample_bynode", std::to_string(c.colsample_bynode)},
        {"min_child_weight", std::to_string(c.min_child_weight)},
        {"scale_pos_weight", std::to_string(c.pos_weight)},
        {"learning_rate", "1"},
        {"seed", std::to_string(c.seed)},
        {"nthread", std::to_string(std::max(c.threads, 1))},
        {"verbosity", "0"},
    };
    for (const auto& [k, v] : params)
        if (XGBoosterSetParam(f.booster_->h, k.c_str(), v.c_str()) != 0)
            return xgb_error("forest: parameter " + k);
    if (XGBoosterUpdateOneIter(f.booster_->h, 0, m.h) != 0) return xgb_error("forest: training");
    f.feature_names_.assign(feature_names.begin(), feature_names.end());
    return f;
}

Expected<Forest> Forest::load(const std::filesystem::path& path) {
    const std::string where = "forest model " + path.string();
    std::ifstream in(path, std::ios::binary);
    if (!in) return make_error(where + ": cannot open the file");
    std::stringstream text;
    text << in.rdbuf();
    const std::string bytes = text.str();
    if (bytes.empty()) return make_error(where + ": the file is empty");
    Forest f;
    f.booster_ = std::make_unique<Booster>();
    if (XGBoosterCreate(nullptr, 0, &f.booster_->h) != 0) return xgb_error(where);
    if (XGBoosterLoadModelFromBuffer(f.booster_->h, bytes.data(),
                                     static_cast<bst_ulong>(bytes.size())) != 0)
        return xgb_error(where + ": not an XGBoost model");
    // Each attribute is copied out at once: XGBoost returns them all in one buffer.
    auto attribute = [&](const char* key) -> Expected<std::optional<std::string>> {
        const char* value = nullptr;
        int found = 0;
        if (XGBoosterGetAttr(f.booster_->h, key, &value, &found) != 0) return xgb_error(where);
        return found ? std::optional<std::string>(value) : std::nullopt;
    };
    // strtod's reading of `text` when it starts with a number.
    auto number = [](const std::string& text) -> std::optional<double> {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (end == text.c_str()) return std::nullopt;
        return v;
    };
    const auto names = attribute(kFeaturesKey);
    if (!names || !*names)
        return make_error(where + ": no " + kFeaturesKey + " attribute (not a mapdiff model)");
    f.feature_names_ = split(**names);
    const auto threshold = attribute(kThresholdKey);
    if (!threshold || !*threshold)
        return make_error(where + ": no " + kThresholdKey + " attribute");
    const std::optional<double> t = number(**threshold);
    if (!t || !(*t >= 0 && *t <= 1))
        return make_error(where + ": " + kThresholdKey + " is not a number in [0, 1]");
    f.threshold = *t;
    const auto trained_with = attribute(kTrainedWithKey);
    if (!trained_with) return trained_with.error();
    if (*trained_with) f.trained_with = **trained_with;
    const auto evidence = attribute(kEvidenceKey);
    if (!evidence) return evidence.error();
    if (*evidence) {
        const std::optional<double> e = number(**evidence);
        if (!e || !(*e >= 0) || !std::isfinite(*e))
            return make_error(where + ": " + kEvidenceKey + " is not a number >= 0");
        f.evidence_min = *e;
    }
    const auto in_place = attribute(kInPlaceKey);
    if (!in_place) return in_place.error();
    if (*in_place) {
        const std::optional<double> s = number(**in_place);
        if (!s || !(*s >= 0 && *s <= 1))
            return make_error(where + ": " + kInPlaceKey + " is not a number in [0, 1]");
        f.max_seen_in_place = *s;
    }
    return f;
}

Expected<void> Forest::save(const std::filesystem::path& path) const {
    const std::string where = "forest model " + path.string();
    if (!booster_) return make_error(where + ": no trained model");
    char number[32], evidence[32], in_place[32];
    std::snprintf(number, sizeof number, "%.6g", threshold);
    std::snprintf(evidence, sizeof evidence, "%.6g", evidence_min);
    std::snprintf(in_place, sizeof in_place, "%.6g", max_seen_in_place);
    if (XGBoosterSetAttr(booster_->h, kFeaturesKey, join(feature_names_).c_str()) != 0 ||
        XGBoosterSetAttr(booster_->h, kThresholdKey, number) != 0 ||
        XGBoosterSetAttr(booster_->h, kEvidenceKey, evidence) != 0 ||
        XGBoosterSetAttr(booster_->h, kInPlaceKey, in_place) != 0 ||
        (!trained_with.empty() &&
         XGBoosterSetAttr(booster_->h, kTrainedWithKey, trained_with.c_str()) != 0))
        return xgb_error(where);
    bst_ulong size = 0;
    const char* bytes = nullptr;
    if (XGBoosterSaveModelToBuffer(booster_->h, R"({"format": "json"})", &size, &bytes) != 0)
        return xgb_error(where);
    std::filesystem::path tmp = path;
    tmp += ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary);
        out.write(bytes, static_cast<std::streamsize>(size));
        if (!out) return make_error(where + ": cannot write the file");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) return make_error(where + ": " + ec.message());
    return {};
}

Expected<std::vector<float>> Forest::predict(std::span<const float> features,
                                             std::size_t columns) const {
    if (!booster_) return make_error("forest: no model");
    if (columns != feature_names_.size())
        return make_error("forest: the model takes " + std::to_string(feature_names_.size()) +
                          " features, given " + std::to_string(columns));
    if (features.empty()) return std::vector<float>{};
    Matrix m;
    if (auto ok = make_matrix(m, features, columns); !ok) return ok.error();
    const char* config = R"({"type": 0, "training": false, "iteration_begin": 0,
                             "iteration_end": 0, "strict_shape": false})";
    const bst_ulong* shape = nullptr;
    bst_ulong dims = 0;
    const float* out = nullptr;
    if (XGBoosterPredictFromDMatrix(booster_->h, m.h, config, &shape, &dims, &out) != 0)
        return xgb_error("forest: prediction");
    return std::vector<float>(out, out + features.size() / columns);
}

}  // namespace mapdiff::occupancy
