// mapdiff.align, evaluate, simulate: the CLI's `align`, `eval` and `simulate` on in-memory data.

#include <pybind11/stl.h>

#include <cmath>

#include "bindings.hpp"
#include "convert.hpp"
#include "mapdiff/align/params.hpp"
#include "mapdiff/eval/cloud_eval.hpp"
#include "mapdiff/sim/scenario.hpp"

namespace mapdiff::python {

namespace {

struct Alignment {
    align::AlignResult result;
    std::string method;
};

Alignment run_align(const Cloud& reference,
                    const Cloud& scan,
                    const py::object& initial,
                    const std::string& method,
                    int threads,
                    const py::kwargs& params) {
    const auto m = value_or_raise(align::parse_method(method), "method");
    const align::AlignConfig cfg = value_or_raise(align::configure_align(settings_from(params)));
    const Eigen::Isometry3d start = pose_from(initial, "initial");
    RunContext ctx;
    ctx.threads = threads;
    Expected<align::AlignResult> result = make_error("");
    {
        py::gil_scoped_release release;
        result = align::align(reference.cloud, scan.cloud, start, m, cfg, ctx);
    }
    return Alignment{value_or_raise(std::move(result)), std::string(align::method_name(m))};
}

py::list align_parameter_list() {
    py::list out;
    for (const ParamInfo& p : describe(align::align_params(), align::AlignConfig{})) {
        py::dict d;
        d["key"] = p.key;
        d["type"] = p.type;
        d["default"] = p.type == "float"  ? py::object(py::float_(std::stod(p.value)))
                       : p.type == "int"  ? py::object(py::int_(std::stoi(p.value)))
                       : p.type == "bool" ? py::object(py::bool_(p.value == "true"))
                                          : py::object(py::str(p.value));
        d["unit"] = p.unit;
        d["help"] = p.help;
        out.append(d);
    }
    return out;
}

py::dict metrics_dict(const Metrics& metrics, std::size_t points, std::uint64_t evaluated) {
    py::dict out;
    for (const auto& [name, value] : metrics_table(metrics)) {
        if (name == "tp" || name == "fp" || name == "fn" || name == "tn")
            out[py::str(name)] = static_cast<std::uint64_t>(value);
        else
            out[py::str(name)] = value;  // NaN where undefined (the CLI writes null)
    }
    out["points"] = points;
    out["evaluated_points"] = evaluated;
    return out;
}

// An array of 0/1 labels, checked as the CLI checks a field.
std::vector<std::uint8_t> labels_from(const py::object& values, const std::string& role) {
    const auto a = py::array::ensure(values);
    if (!a) raise_value(role + ": expected a Cloud or an array of 0/1 labels");
    return value_or_raise(binary_labels(field_from("change", a)), role);
}

py::dict evaluate(const py::object& prediction,
                  const py::object& truth,
                  const std::string& prediction_field,
                  const std::string& truth_field,
                  const py::object& valid) {
    if (py::isinstance<Cloud>(prediction) && py::isinstance<Cloud>(truth)) {
        if (!valid.is_none())
            raise_value("valid: only with arrays (clouds use their finite points)");
        const Cloud& p = prediction.cast<const Cloud&>();
        const Cloud& t = truth.cast<const Cloud&>();
        const auto e =
            value_or_raise(evaluate_clouds(p.cloud, t.cloud, p.name("prediction"), t.name("truth"),
                                           prediction_field, truth_field));
        return metrics_dict(e.metrics, e.points, e.evaluated_points);
    }
    const auto predicted = labels_from(prediction, "prediction");
    const auto actual = labels_from(truth, "truth");
    if (predicted.size() != actual.size())
        raise_value("prediction: " + std::to_string(predicted.size()) + " labels, but truth has " +
                    std::to_string(actual.size()) +
                    " (evaluate compares point by point, in order)");
    std::vector<std::uint8_t> mask;
    if (!valid.is_none()) mask = labels_from(valid, "valid");
    const auto c = value_or_raise(confusion(predicted, actual, mask), "prediction");
    return metrics_dict(metrics(c), predicted.size(), c.total());
}

py::object box_tuple(const sim::Box3& b) {
    if (!b.valid()) return py::none();
    return py::make_tuple(py::make_tuple(b.min.x(), b.min.y(), b.min.z()),
                          py::make_tuple(b.max.x(), b.max.y(), b.max.z()));
}

py::dict simulation_dict(sim::Simulation s) {
    py::dict out;
    out["scenario"] = s.scenario;
    out["seed"] = s.seed;
    py::dict params;
    for (const auto& [k, v] : s.parameters) params[py::str(k)] = v;
    out["parameters"] = params;
    out["reference_sensor"] = s.reference_sensor;
    out["scan_sensor"] = s.scan_sensor;
    out["reference"] = Cloud{std::move(s.reference), ""};
    py::list reference_scans, stations, scans, poses, true_poses, times;
    for (auto& c : s.reference_scans) reference_scans.append(Cloud{std::move(c), ""});
    for (const auto& p : s.stations) stations.append(matrix_array(p));
    for (auto& scan : s.scans) {
        scans.append(Cloud{std::move(scan.cloud), ""});
        poses.append(matrix_array(scan.estimated_pose));
        true_poses.append(matrix_array(scan.true_pose));
        times.append(scan.time_s);
    }
    out["reference_scans"] = reference_scans;
    out["station_poses"] = stations;
    out["station_times_s"] = s.station_times_s;
    out["scans"] = scans;
    out["poses"] = poses;
    out["true_poses"] = true_poses;
    out["times_s"] = times;
    py::list objects;
    for (const auto& o : s.objects) {
        py::dict d;
        d["id"] = o.id;
        d["name"] = o.name;
        d["shape"] = o.shape;
        d["kind"] = std::string(sim::change_kind_name(o.kind));
        d["size_m"] = py::make_tuple(o.size_m.x(), o.size_m.y(), o.size_m.z());
        d["reference_box"] = box_tuple(o.reference_box);
        d["current_box"] = box_tuple(o.current_box);
        d["scans"] = o.scans;
        objects.append(d);
    }
    out["objects"] = objects;
    return out;
}

py::dict simulate(const std::string& scenario,
                  std::uint64_t seed,
                  int threads,
                  const py::kwargs& overrides) {
    sim::ScenarioSettings settings;
    for (auto& kv : settings_from(overrides)) settings.push_back(std::move(kv));
    RunContext ctx;
    ctx.threads = threads;
    Expected<sim::Simulation> s = make_error("");
    {
        py::gil_scoped_release release;
        s = sim::simulate_scenario(scenario, seed, settings, ctx);
    }
    return simulation_dict(value_or_raise(std::move(s)));
}

py::list scenario_list() {
    py::list out;
    for (const auto& info : sim::scenarios()) {
        py::list params;
        for (std::size_t k = 0; k < info.defaults.size(); ++k) {
            py::dict p;
            p["key"] = info.defaults[k].first;
            p["default"] = info.defaults[k].second;
            p["help"] = k < info.help.size() ? info.help[k] : "";
            params.append(p);
        }
        py::dict d;
        d["name"] = info.name;
        d["summary"] = info.summary;
        d["parameters"] = params;
        out.append(d);
    }
    return out;
}

}  // namespace

void bind_tools(py::module_& m) {
    py::class_<Alignment>(m, "Alignment",
                          "What align found: the scan -> reference pose and how good it is.")
        .def_property_readonly(
            "pose", [](const Alignment& a) { return matrix_array(a.result.pose); },
            "4x4 scan -> reference (world)")
        .def_property_readonly("pose_xyz_quat",
                               [](const Alignment& a) {
                                   const Eigen::Quaterniond q(a.result.pose.linear());
                                   const Eigen::Vector3d t = a.result.pose.translation();
                                   return py::make_tuple(t.x(), t.y(), t.z(), q.x(), q.y(), q.z(),
                                                         q.w());
                               })
        .def_property_readonly("fitness", [](const Alignment& a) { return a.result.fitness; })
        .def_property_readonly("rmse_m", [](const Alignment& a) { return a.result.rmse_m; })
        .def_property_readonly("inlier_ratio",
                               [](const Alignment& a) { return a.result.inlier_ratio; })
        .def_property_readonly("iterations", [](const Alignment& a) { return a.result.iterations; })
        .def_property_readonly("converged", [](const Alignment& a) { return a.result.converged; })
        .def_property_readonly(
            "message", [](const Alignment& a) { return a.result.message; },
            "why it did not converge, or a summary")
        .def_property_readonly("time_ms", [](const Alignment& a) { return a.result.time_ms; })
        .def_property_readonly("method", [](const Alignment& a) { return a.method; })
        .def("__repr__", [](const Alignment& a) {
            return "<mapdiff.Alignment " + a.method +
                   (a.result.converged ? " converged" : " not converged") + ", fitness " +
                   std::to_string(a.result.fitness) + ">";
        });

    m.def("align", &run_align, py::arg("reference"), py::arg("scan"),
          py::arg("initial") = py::none(), py::kw_only(), py::arg("method") = "icp",
          py::arg("threads") = 0,
          R"(align(reference, scan, initial=None, *, method='icp', threads=0, **params) -> Alignment

`mapdiff align`: icp (GICP), ndt, or pf (NDT particle filter, then NDT). initial: as detect's
scan_pose. params: see align_parameters(). Not converging is a result (converged False, the
reason in message), not an exception.)");
    m.def("align_parameters", &align_parameter_list,
          "align's parameters: key, type, default, unit, help");
    m.def(
        "evaluate", &evaluate, py::arg("prediction"), py::arg("truth"),
        py::arg("prediction_field") = "change", py::arg("truth_field") = "change",
        py::arg("valid") = py::none(),
        R"(evaluate(prediction, truth, prediction_field='change', truth_field='change', valid=None)

`mapdiff eval`: two Clouds (their change fields, point by point, NaN points of the prediction
left out) or two arrays of 0/1 labels (valid: an optional 0/1 mask of the entries to count).
Returns kappa, precision, recall, f1, iou, accuracy, sa, da, aa, ha (NaN where undefined),
tp, fp, fn, tn, points, evaluated_points.)");
    m.def("simulate", &simulate, py::arg("scenario"), py::arg("seed") = 1, py::kw_only(),
          py::arg("threads") = 0,
          R"(simulate(scenario, seed=1, *, threads=0, **overrides) -> dict

`mapdiff simulate` without files: reference (Cloud, world frame, change = 1 on removed
objects), reference_scans and station_poses, scans (Clouds in the sensor frame, change = 1 on
appeared objects), poses (4x4 estimated, with localisation error; what poses.txt holds),
true_poses, times_s, objects (id, name, shape, kind, size_m, reference_box, current_box,
scans), parameters (every key with the value used). See scenarios().)");
    m.def("scenarios", &scenario_list, "the simulated scenarios and their parameters");
}

}  // namespace mapdiff::python
