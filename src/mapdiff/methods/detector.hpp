#pragma once
// The one interface every change-detection method sits behind (DESIGN.md): a plain config
// struct, a model built once from the reference, and a detect step over each scan. A Detector
// object only carries its immutable config; all state lives in the Model it returns.

#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/change_result.hpp"
#include "mapdiff/core/context.hpp"
#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff {

class Model {
  public:
    virtual ~Model() = default;
};

class Detector {
  public:
    virtual ~Detector() = default;
    virtual std::string_view name() const = 0;
    virtual std::vector<ParamInfo> parameters() const = 0;  // the values in use
    // The expensive, once-per-reference step.
    virtual Expected<std::shared_ptr<const Model>> build(const PointCloud& reference,
                                                         const RunContext& ctx) const = 0;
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
};

// Wraps a method written as free functions: M::Config, M::Model, M::kName, M::params(),
// M::validate(cfg) -> std::string (empty when fine), M::build(ref, cfg, ctx), M::detect(model,
// scan, cfg, ctx), and optionally M::detect_at(model, scan, cores, cfg, ctx).
template <class M>
class MethodDetector final : public Detector {
  public:
    explicit MethodDetector(typename M::Config config) : config_(std::move(config)) {}
    std::string_view name() const override { return M::kName; }
    std::vector<ParamInfo> parameters() const override { return describe(M::params(), config_); }
    Expected<std::shared_ptr<const Model>> build(const PointCloud& reference,
                                                 const RunContext& ctx) const override {
        auto model = M::build(reference, config_, ctx);
        if (!model) return model.error();
        return std::shared_ptr<const Model>(std::make_shared<Held>(std::move(model).value()));
    }
    Expected<ChangeResult> detect(const Model& model,
                                  const PointCloud& scan,
                                  const RunContext& ctx) const override {
        const auto* held = dynamic_cast<const Held*>(&model);
        if (!held) return make_error(std::string("model was not built by method ") + M::kName);
        return M::detect(held->value, scan, config_, ctx);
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
            return M::detect_at(held->value, scan, cores, config_, ctx);
        } else {
            return Detector::detect_at(model, scan, cores, ctx);
        }
    }
    const typename M::Config& config() const { return config_; }

  private:
    // The method's own model type needs no base class; it is wrapped here.
    struct Held final : Model {
        explicit Held(typename M::Model m) : value(std::move(m)) {}
        typename M::Model value;
    };
    typename M::Config config_;
};

}  // namespace mapdiff
