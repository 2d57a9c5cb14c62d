#pragma once
// The one interface every change-detection method sits behind (DESIGN.md): a plain config
// struct, a model built once from the reference, and a detect step over each scan. A Detector
// object only carries its immutable config; all state lives in the Model it returns.

#include <Eigen/Core>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/params.hpp"
#include "mapdiff/methods/platform.hpp"

namespace mapdiff {

class Model {
  public:
    virtual ~Model() = default;
    // The reference's origin: the model's coordinates are relative to it, so a scan must be put
    // relative to it too (matters for a model loaded from a file, without its reference).
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
};

class Detector {
  public:
    virtual ~Detector() = default;
    virtual std::string_view name() const = 0;
    virtual std::vector<ParamInfo> parameters() const = 0;  // the values in use
    // The expensive, once-per-reference step.
    virtual Expected<std::shared_ptr<const Model>> build(const PointCloud& reference,
                                                         const RunContext& ctx) const = 0;
    // The reference as the scans it was made of, all in one frame and origin, each with its
    // sensor_pose: for methods that cast rays from every scan's own sensor (builds_from_scans()
    // true). The others take the merged cloud through build().
    virtual bool builds_from_scans() const { return false; }
    virtual Expected<std::shared_ptr<const Model>> build_from_scans(
        std::span<const PointCloud> scans, const RunContext& ctx) const {
        (void)scans;
        (void)ctx;
        std::string message("method ");
        message.append(name()).append(" builds on one merged reference cloud");
        return make_error(std::move(message));
    }
    // `scan` must be expressed in the reference's frame and origin (see detect_change).
    virtual Expected<ChangeResult> detect(const Model& model,
                                          const PointCloud& scan,
                                          const RunContext& ctx) const = 0;
    // Detection reported at given points (`cores`, in the reference frame like `scan`) rather
    // than at the scan's points; the result's output_points are those points. Only methods that
    // measure at arbitrary places (m3c2) take them.
    virtual Expected<ChangeResult> detect_at(const Model& model,
                                             const PointCloud& scan,
                                             const PointCloud& cores,
                                             const RunContext& ctx) const {
        (void)model;
        (void)scan;
        (void)cores;
        (void)ctx;
        std::string message("method ");
        message.append(name()).append(" does not take core points");
        return make_error(std::move(message));
    }
    // Model files (detect --save-model / --model), for methods whose model can be saved.
    virtual bool has_model_files() const { return false; }
    virtual Expected<void> save_model(const Model& model, const std::filesystem::path& path) const {
        (void)model;
        (void)path;
        return no_model_files();
    }
    virtual Expected<std::shared_ptr<const Model>> load_model(
        const std::filesystem::path& path) const {
        (void)path;
        return no_model_files();
    }

  protected:
    Error no_model_files() const {
        std::string message("method ");
        message.append(name()).append(" has no model files");
        return make_error(std::move(message));
    }
};

// Wraps a method written as free functions: M::Config, M::Model, M::kName, M::params(),
// M::validate(cfg) -> std::string (empty when fine), M::build(ref, cfg, ctx), M::detect(model,
// scan, cfg, ctx), and optionally M::detect_at(model, scan, cores, cfg, ctx), and model files:
// M::save_model(path, model) -> Expected<void>, M::load_model(path, cfg) -> Expected<M::Model>
// (which rejects a file built with other parameters than cfg), M::origin(model). A method with
// M::kCropsPlatform gets platform.hpp's min_range_m and reference_origin, applied here around it.
template <class M>
class MethodDetector final : public Detector {
    static constexpr bool kCrop = requires { M::kCropsPlatform; };

  public:
    explicit MethodDetector(typename M::Config config, PlatformCrop crop = {})
        : config_(std::move(config)), crop_(std::move(crop)) {}
    std::string_view name() const override { return M::kName; }
    std::vector<ParamInfo> parameters() const override {
        std::vector<ParamInfo> out = describe(M::params(), config_);
        if constexpr (kCrop) {
            auto more = describe(platform_crop_params(), crop_);
            out.insert(out.end(), more.begin(), more.end());
        }
        return out;
    }
    Expected<std::shared_ptr<const Model>> build(const PointCloud& reference,
                                                 const RunContext& ctx) const override {
        Platform platform;
        if constexpr (kCrop) platform = reference_platform(reference, crop_);
        auto model = platform.points.empty()
                         ? M::build(reference, config_, ctx)
                         : M::build(without_platform(reference, platform.points), config_, ctx);
        if (!model) return model.error();
        auto held = hold(std::move(model).value(), reference.origin);
        held->reference_platform = std::move(platform);
        return std::shared_ptr<const Model>(std::move(held));
    }
    bool builds_from_scans() const override {
        return requires(std::span<const PointCloud> scans, const RunContext& ctx) {
            M::build_scans(scans, config_, ctx);
        };
    }
    Expected<std::shared_ptr<const Model>> build_from_scans(std::span<const PointCloud> scans,
                                                            const RunContext& ctx) const override {
        if constexpr (requires { M::build_scans(scans, config_, ctx); }) {
            if (scans.empty()) return make_error("no reference scans");
            auto model = M::build_scans(scans, config_, ctx);
            if (!model) return model.error();
            return std::shared_ptr<const Model>(
                hold(std::move(model).value(), scans.front().origin));
        } else {
            return Detector::build_from_scans(scans, ctx);
        }
    }
    Expected<ChangeResult> detect(const Model& model,
                                  const PointCloud& scan,
                                  const RunContext& ctx) const override {
        const auto* held = dynamic_cast<const Held*>(&model);
        if (!held) return make_error(std::string("model was not built by method ") + M::kName);
        return cropped(*held, scan, [&](const PointCloud& s) {
            return M::detect(held->value, s, config_, ctx);
        });
    }
    Expected<ChangeResult> detect_at(const Model& model,
                                     const PointCloud& scan,
                                     const PointCloud& cores,
                                     const RunContext& ctx) const override {
        if constexpr (requires(const typename M::Model& m) {
                          M::detect_at(m, scan, cores, config_, ctx);
                      }) {
            const auto* held = dynamic_cast<const Held*>(&model);
            if (!held) return make_error(std::string("model was not built by method ") + M::kName);
            return cropped(*held, scan, [&](const PointCloud& s) {
                return M::detect_at(held->value, s, cores, config_, ctx);
            });
        } else {
            return Detector::detect_at(model, scan, cores, ctx);
        }
    }
    bool has_model_files() const override {
        return requires(const typename M::Model& m, const std::filesystem::path& path) {
            M::save_model(path, m);
        };
    }
    Expected<void> save_model(const Model& model,
                              const std::filesystem::path& path) const override {
        if constexpr (requires(const typename M::Model& m) { M::save_model(path, m); }) {
            const auto* held = dynamic_cast<const Held*>(&model);
            if (!held) return make_error(std::string("model was not built by method ") + M::kName);
            return M::save_model(path, held->value);
        } else {
            return Detector::save_model(model, path);
        }
    }
    Expected<std::shared_ptr<const Model>> load_model(
        const std::filesystem::path& path) const override {
        if constexpr (requires { M::load_model(path, config_); }) {
            auto loaded = M::load_model(path, config_);
            if (!loaded) return loaded.error();
            const Eigen::Vector3d origin = M::origin(*loaded);
            auto held = hold(std::move(loaded).value(), origin);
            // No reference points in a file: only a given reference_origin places its platform.
            if (auto given = parse_position(crop_.reference_origin))
                held->reference_platform.sensor = Eigen::Vector3f((*given - origin).cast<float>());
            return std::shared_ptr<const Model>(std::move(held));
        } else {
            return Detector::load_model(path);
        }
    }
    const typename M::Config& config() const { return config_; }
    const PlatformCrop& crop() const { return crop_; }

  private:
    // The method's own model type needs no base class; it is wrapped here.
    struct Held final : Model {
        explicit Held(typename M::Model m) : value(std::move(m)) {}
        typename M::Model value;
        Platform reference_platform;  // the points left out of the build (none from a file)
    };
    static std::shared_ptr<Held> hold(typename M::Model model, const Eigen::Vector3d& origin) {
        auto held = std::make_shared<Held>(std::move(model));
        held->origin = origin;
        return held;
    }
    // `run` on the scan without its platform, whose entries (and the reference's) then say
    // "no change".
    template <class Run>
    Expected<ChangeResult> cropped(const Held& held, const PointCloud& scan, Run run) const {
        if constexpr (!kCrop) {
            (void)held;
            return run(scan);
        } else {
            const Platform platform = scan_platform(scan, crop_);
            auto result =
                platform.points.empty() ? run(scan) : run(without_platform(scan, platform.points));
            if (result)
                clear_platform(*result, platform, held.reference_platform, crop_.min_range_m);
            return result;
        }
    }
    typename M::Config config_;
    PlatformCrop crop_;
};

}  // namespace mapdiff
