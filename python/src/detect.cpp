// mapdiff.methods, detect, build_model, load_model, Sequence: the CLI's `methods`, `detect`
// (with --model / --save-model) and `sequence`, on in-memory clouds.

#include <pybind11/stl.h>

#include <optional>

#include "bindings.hpp"
#include "convert.hpp"
#include "mapdiff/align/params.hpp"
#include "mapdiff/align/sequence_aligner.hpp"
#include "mapdiff/core/transform.hpp"
#include "mapdiff/methods/annotate.hpp"
#include "mapdiff/methods/change_tracker.hpp"
#include "mapdiff/methods/online.hpp"
#include "mapdiff/methods/registry.hpp"

namespace mapdiff::python {

namespace {

// A model built once from a reference (or read from a file) with the detector that made it, so
// that detecting with it uses the same parameters.
struct BuiltModel {
    std::shared_ptr<const Detector> detector;
    std::shared_ptr<const Model> model;
    std::size_t reference_size = 0;  // 0: unknown (loaded from a file)
    std::string source;              // the model file, when loaded
};

struct Result {
    ChangeResult result;
    std::string method;
    std::vector<ParamInfo> parameters;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // of the reference frame's coordinates
};

py::object typed_value(const ParamInfo& p) {
    if (p.type == "float") return py::float_(std::stod(p.value));
    if (p.type == "int") return py::int_(std::stoi(p.value));
    if (p.type == "bool") return py::bool_(p.value == "true");
    return py::str(p.value);
}

py::dict parameters_dict(const std::vector<ParamInfo>& params) {
    py::dict out;
    for (const ParamInfo& p : params) out[py::str(p.key)] = typed_value(p);
    return out;
}

py::list parameter_list(const std::vector<ParamInfo>& params) {
    py::list out;
    for (const ParamInfo& p : params) {
        py::dict d;
        d["key"] = p.key;
        d["type"] = p.type;
        d["default"] = typed_value(p);
        d["unit"] = p.unit;
        d["help"] = p.help;
        out.append(d);
    }
    return out;
}

py::list methods_list() {
    py::list out;
    for (const MethodEntry& e : method_registry()) {
        py::dict d;
        d["name"] = e.name;
        d["summary"] = e.summary;
        d["source"] = e.source;
        d["parameters"] = parameter_list(e.defaults);
        auto detector = e.make({});
        d["model_files"] = detector && (*detector)->has_model_files();
        d["reads_free_space"] = e.reads_free_space;
        out.append(d);
    }
    return out;
}

std::shared_ptr<const Detector> detector_for(const std::string& method, const Settings& settings) {
    return value_or_raise(make_detector(method, settings));
}

void check_cloud(const Cloud& c, const std::string& role) {
    if (std::string p = check_input(c.cloud); !p.empty()) raise_value(c.name(role) + ": " + p);
}

// A Cloud, or a list of them merged as the CLI merges repeated --reference files.
struct Reference {
    std::optional<PointCloud> merged;
    const PointCloud* cloud = nullptr;
    std::string name;
};

Reference reference_from(const py::object& reference) {
    Reference r;
    if (py::isinstance<Cloud>(reference)) {
        const Cloud& c = reference.cast<const Cloud&>();
        check_cloud(c, "reference");
        r.cloud = &c.cloud;
        r.name = c.name("reference");
        return r;
    }
    std::vector<PointCloud> clouds;
    for (const auto& item : reference.cast<py::list>()) {
        const Cloud& c = item.cast<const Cloud&>();
        check_cloud(c, "reference");
        clouds.push_back(c.cloud);
    }
    if (clouds.empty()) raise_value("reference: an empty list");
    std::vector<std::string> dropped;
    r.merged = concatenate(clouds, &dropped);
    for (const auto& name : dropped) {
        const std::string warning =
            "reference field '" + name + "' is not in every reference cloud; dropped";
        if (PyErr_WarnEx(PyExc_UserWarning, warning.c_str(), 1) != 0) throw py::error_already_set();
    }
    r.cloud = &*r.merged;
    r.name = "references";
    return r;
}

Result run_detect(const Detector& detector,
                  const BuiltModel* model,
                  const Reference* reference,
                  const Cloud& scan,
                  const py::object& scan_pose,
                  const py::object& core_points,
                  int threads) {
    check_cloud(scan, "scan");
    if (std::size_t bad = count_nonfinite(scan.cloud)) {
        // The CLI's stderr line, as a warning: NaN points (organized RGB-D frames) are expected.
        const std::string warning = scan.name("scan") + ": " + std::to_string(bad) +
                                    " non-finite points kept in place, marked unchanged";
        if (PyErr_WarnEx(PyExc_UserWarning, warning.c_str(), 1) != 0) throw py::error_already_set();
    }
    const Eigen::Isometry3d pose = pose_from(scan_pose, "scan_pose");
    const Cloud* cores = core_points.is_none() ? nullptr : &core_points.cast<const Cloud&>();
    if (cores) check_cloud(*cores, "cores");
    RunContext ctx;
    ctx.threads = threads;
    const std::string method(detector.name());
    Expected<ChangeResult> result = make_error("");
    {
        py::gil_scoped_release release;
        const PointCloud* c = cores ? &cores->cloud : nullptr;
        result = model ? detect_with_model(detector, *model->model, model->reference_size,
                                           scan.cloud, pose, ctx, c)
                       : detect_change(detector, *reference->cloud, scan.cloud, pose, ctx, c);
    }
    if (!result) {
        const std::string message = method + ": " + result.error().message;
        if (message.find("broke its contract") != std::string::npos) raise_runtime(message);
        raise_value(message);
    }
    return Result{std::move(result).value(), method, detector.parameters(),
                  model ? model->model->origin : reference->cloud->origin};
}

Result detect(const std::string& method,
              const py::object& reference,
              const Cloud& scan,
              const py::object& scan_pose,
              const py::object& model,
              const py::object& core_points,
              int threads,
              const py::kwargs& params) {
    const Settings settings = settings_from(params);
    if (model.is_none() == reference.is_none()) raise_value("give either a reference or a model");
    if (!model.is_none()) {
        const BuiltModel& m = model.cast<const BuiltModel&>();
        if (!settings.empty())
            raise_value("parameters come with the model: give them to build_model or load_model");
        if (m.detector->name() != method)
            raise_value("the model was built by method " + std::string(m.detector->name()) +
                        ", not " + method);
        return run_detect(*m.detector, &m, nullptr, scan, scan_pose, core_points, threads);
    }
    const auto detector = detector_for(method, settings);
    const Reference ref = reference_from(reference);
    return run_detect(*detector, nullptr, &ref, scan, scan_pose, core_points, threads);
}

BuiltModel build_model(const std::string& method,
                       const py::object& reference,
                       int threads,
                       const py::kwargs& params) {
    BuiltModel out;
    out.detector = detector_for(method, settings_from(params));
    const Reference ref = reference_from(reference);
    RunContext ctx;
    ctx.threads = threads;
    Expected<std::shared_ptr<const Model>> built = make_error("");
    {
        py::gil_scoped_release release;
        built = out.detector->build(*ref.cloud, ctx);
    }
    out.model = value_or_raise(std::move(built), ref.name);
    out.reference_size = ref.cloud->size();
    return out;
}

BuiltModel load_model(const std::string& method,
                      const std::string& path,
                      const py::kwargs& params) {
    BuiltModel out;
    out.detector = detector_for(method, settings_from(params));
    if (!out.detector->has_model_files()) raise_value("method " + method + " has no model files");
    Expected<std::shared_ptr<const Model>> loaded = make_error("");
    {
        py::gil_scoped_release release;
        loaded = out.detector->load_model(path);
    }
    if (!loaded) {
        std::error_code ec;
        if (!std::filesystem::exists(path, ec)) raise_os(loaded.error().message, path);
        raise_value(loaded.error().message);
    }
    out.model = std::move(loaded).value();
    out.source = path;
    return out;
}

void save_model(const BuiltModel& m, const std::string& path) {
    if (!m.detector->has_model_files())
        raise_value("method " + std::string(m.detector->name()) + " has no model files");
    Expected<void> saved;
    {
        py::gil_scoped_release release;
        saved = m.detector->save_model(*m.model, path);
    }
    std::filesystem::path dir = std::filesystem::path(path).parent_path();
    if (!saved) raise_os(saved.error().message, dir.empty() ? "." : dir);
}

// `mapdiff sequence` one scan at a time: the model built once, then each scan judged in turn
// (ndt-class with voting votes over the sequence; every other method detects per scan). With
// `align`, each scan is first aligned from its pose as `sequence --align` does. A method's
// clusters (occupancy) are mapped over the sortie as `sequence --n-overlap --evidence` maps them.
struct Sequence {
    std::shared_ptr<const Detector> detector;  // before `online`, which refers to it
    std::unique_ptr<OnlineDetector> online;
    std::unique_ptr<SequenceChangeMap> map;
    std::unique_ptr<ChangeTracker> tracker;
    bool tracks = false;                      // some scan reported clusters
    std::vector<std::string> last_confirmed;  // the last scan's confirmations, one line each
    std::optional<align::SequenceAligner> aligner;
    std::optional<align::ScanAlignment> last_alignment;
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    std::size_t reference_size = 0;
    std::size_t scans = 0;
    int threads = 0;
};

std::unique_ptr<Sequence> make_sequence(const std::string& method,
                                        const py::object& reference,
                                        int threads,
                                        const std::string& align_method,
                                        const py::object& align_params,
                                        bool allow_degenerate,
                                        bool align_chain,
                                        int n_overlap,
                                        double evidence,
                                        double seen_in_place,
                                        int retire_after,
                                        const py::kwargs& params) {
    auto s = std::make_unique<Sequence>();
    s->detector = detector_for(method, settings_from(params));
    s->online = std::make_unique<OnlineDetector>(*s->detector);
    const change_map::Config tracking = value_or_raise(
        mapping_config(*s->detector, n_overlap, evidence, seen_in_place, retire_after));
    s->online->track_presence(tracking.max_seen_in_place < 1.0);
    s->threads = threads;
    std::optional<align::Method> how;
    align::AlignConfig align_cfg;
    if (align_method != "none") {
        how = value_or_raise(align::parse_method(align_method), "align");
        const py::kwargs given = align_params.is_none()
                                     ? py::kwargs()
                                     : py::reinterpret_borrow<py::kwargs>(py::dict(align_params));
        align_cfg = value_or_raise(align::configure_align(settings_from(given)), "align_params");
    } else if (!align_params.is_none() || allow_degenerate || align_chain) {
        raise_value("align_params, allow_degenerate and align_chain need align='icp'|'ndt'|'pf'");
    }
    const Reference ref = reference_from(reference);
    RunContext ctx;
    ctx.threads = threads;
    Expected<void> built;
    Expected<align::PreparedReference> prepared = make_error("");
    {
        py::gil_scoped_release release;
        built = s->online->build(*ref.cloud, ctx);
        if (built && how) prepared = align::prepare_reference(*ref.cloud, *how, align_cfg, ctx);
    }
    if (!built) raise_value(ref.name + ": " + built.error().message);
    if (how) {
        if (!prepared) raise_value(ref.name + ": " + prepared.error().message);
        s->aligner.emplace(std::move(*prepared),
                           align::SequenceAlignConfig{allow_degenerate, align_chain});
    }
    s->origin = ref.cloud->origin;
    s->reference_size = ref.cloud->size();
    s->map = std::make_unique<SequenceChangeMap>(*s->online, s->origin);
    s->tracker = std::make_unique<ChangeTracker>(tracking, s->origin);
    return s;
}

Result sequence_detect(Sequence& s, const Cloud& scan, const py::object& scan_pose) {
    check_cloud(scan, "scan");
    Eigen::Isometry3d pose = pose_from(scan_pose, "scan_pose");
    RunContext ctx;
    ctx.threads = s.threads;
    Expected<ChangeResult> result = make_error("");
    Expected<align::ScanAlignment> alignment = make_error("");
    PointCloud aligned;
    {
        py::gil_scoped_release release;
        if (s.aligner) alignment = s.aligner->next(scan.cloud, pose, ctx);
        if (alignment) pose = alignment->pose;
        if (!s.aligner || alignment) {
            aligned = to_reference_frame(scan.cloud, pose, s.origin);
            result = s.online->detect(aligned, ctx);
        }
    }
    if (s.aligner && !alignment)
        raise_value(scan.name("scan") + ": align: " + alignment.error().message);
    if (!result) raise_value(scan.name("scan") + ": " + result.error().message);
    if (s.aligner) s.last_alignment = std::move(*alignment);
    const std::string method(s.detector->name());
    if (std::string p = check_result(*result, s.reference_size, scan.cloud.size()); !p.empty())
        raise_runtime(method + " broke its contract: " + p);
    s.map->add(aligned, *result, static_cast<std::uint32_t>(s.scans));
    s.tracks = s.tracks || !result->clusters.empty();
    s.last_confirmed.clear();
    for (const auto& c : s.tracker->add(*result, aligned))
        s.last_confirmed.push_back(s.tracker->describe(c, s.scans));
    ++s.scans;
    return Result{std::move(result).value(), method, s.detector->parameters(), s.origin};
}

// The confirmed clusters as `mapdiff sequence`'s summary.json lists them.
py::list confirmed_list(const Sequence& s) {
    py::list out;
    const auto& clusters = s.tracker->map().clusters;
    for (std::size_t i = 0; i < clusters.size(); ++i) {
        const change_map::Cluster& c = clusters[i];
        if (!is_confirmed(c)) continue;
        const change_map::Box& b = c.observation.box;
        py::dict d;
        d["id"] = i;
        d["scan"] = c.scan;
        d["direction"] =
            c.observation.kind == change_map::Kind::Appearing ? "appearing" : "disappearing";
        d["status"] = status_name(c.status);
        d["supporting_scans"] = c.supporting_scans;
        d["score"] = c.observation.score;
        d["points"] = c.observation.point_count;
        d["box_min"] = py::make_tuple(b.min.x(), b.min.y(), b.min.z());
        d["box_max"] = py::make_tuple(b.max.x(), b.max.y(), b.max.z());
        out.append(d);
    }
    return out;
}

py::object alignment_dict(const Sequence& s) {
    if (!s.last_alignment) return py::none();
    const align::ScanAlignment& a = *s.last_alignment;
    py::dict d;
    d["used"] = a.used;
    d["pose"] = matrix_array(a.pose);
    d["start"] = matrix_array(a.start);
    d["fallback"] = a.fallback;
    d["converged"] = a.result.converged;
    d["degenerate"] = a.result.degenerate;
    d["message"] = a.result.message;
    d["fitness"] = a.result.fitness;
    d["rmse_m"] = a.result.rmse_m;
    d["iterations"] = a.result.iterations;
    d["time_ms"] = a.result.time_ms;
    return d;
}

template <class T>
py::array_t<T> array_of(const std::vector<T>& v) {
    return py::array_t<T>(static_cast<py::ssize_t>(v.size()), v.data());
}

py::array_t<std::int64_t> changed_indices(const std::vector<std::uint8_t>& change) {
    std::vector<std::int64_t> idx;
    for (std::size_t i = 0; i < change.size(); ++i)
        if (change[i]) idx.push_back(static_cast<std::int64_t>(i));
    return array_of(idx);
}

py::list clusters_list(const Result& r) {
    py::list out;
    for (const Cluster& c : r.result.clusters) {
        py::dict d;
        d["id"] = c.id;
        d["appeared"] = c.appeared;
        d["points"] = c.num_points;
        d["score"] = c.score;
        const Eigen::Vector3d lo = r.origin + c.box_min.cast<double>();
        const Eigen::Vector3d hi = r.origin + c.box_max.cast<double>();
        d["box_min"] = py::make_tuple(lo.x(), lo.y(), lo.z());
        d["box_max"] = py::make_tuple(hi.x(), hi.y(), hi.z());
        out.append(d);
    }
    return out;
}

py::dict timings_dict(const ChangeResult& r) {
    py::dict out;
    double total = 0;
    for (const StageTime& t : r.timings) {
        out[py::str(t.stage)] = t.ms;
        total += t.ms;
    }
    out["total"] = total;
    return out;
}

void bind_result(py::module_& m) {
    py::class_<Result>(m, "Result", R"(What detect found, as arrays.

Scan side (one entry per scan point, in input order; per core point with core_points or
m3c2's voxel cores): change (uint8, 1 = new), score (float32, higher = more likely changed,
NaN for NaN points), fields (the method's extra outputs). Reference side (one entry per
reference point, or per voxel when removed_points is not None): removed (uint8, 1 = gone),
removed_score, observed (1 = the scan saw that place), removed_indices.)")
        .def("__repr__",
             [](const Result& r) {
                 std::string out = "<mapdiff.Result " + r.method + ": " +
                                   std::to_string(r.result.scan_changed_count()) + " of " +
                                   std::to_string(r.result.scan_change.size()) + " new";
                 if (!r.result.reference_change.empty())
                     out += ", " + std::to_string(r.result.reference_changed_count()) + " of " +
                            std::to_string(r.result.reference_change.size()) + " gone";
                 return out + ">";
             })
        .def_property_readonly("method", [](const Result& r) { return r.method; })
        .def_property_readonly(
            "parameters", [](const Result& r) { return parameters_dict(r.parameters); },
            "the parameter values used")
        .def_property_readonly("change",
                               [](const Result& r) { return array_of(r.result.scan_change); })
        .def_property_readonly("score",
                               [](const Result& r) { return array_of(r.result.scan_score); })
        .def_property_readonly(
            "fields",
            [](const Result& r) {
                py::dict out;
                for (const Field& f : r.result.scan_fields) out[py::str(f.name)] = field_array(f);
                return out;
            },
            "the method's extra per-point outputs (e.g. m3c2_distance)")
        .def_property_readonly(
            "output_points",
            [](const Result& r) -> py::object {
                if (!r.result.output_points) return py::none();
                return py::cast(Cloud{*r.result.output_points, ""});
            },
            "the points the scan side describes when they are not the scan's (m3c2 cores), in "
            "the reference frame; None otherwise")
        .def_property_readonly("removed",
                               [](const Result& r) { return array_of(r.result.reference_change); })
        .def_property_readonly("removed_score",
                               [](const Result& r) { return array_of(r.result.reference_score); })
        .def_property_readonly(
            "observed", [](const Result& r) { return array_of(r.result.reference_observed); })
        .def_property_readonly(
            "removed_indices",
            [](const Result& r) { return changed_indices(r.result.reference_change); },
            "indices of the reference entries that are gone")
        .def_property_readonly(
            "removed_points",
            [](const Result& r) -> py::object {
                if (r.result.reference_points.empty()) return py::none();
                return world_points(r.result.reference_points, r.origin);
            },
            "(M, 3) world coordinates of the voxel centres the reference side describes, or None "
            "when it describes the reference points themselves")
        .def_property_readonly("clusters", &clusters_list,
                               "list of dicts: id, appeared, points, score, box_min, box_max "
                               "(world coordinates)")
        .def_property_readonly("timings_ms", [](const Result& r) { return timings_dict(r.result); })
        .def_property_readonly(
            "derived",
            [](const Result& r) {
                py::dict out;
                for (const auto& [k, v] : r.result.derived) out[py::str(k)] = v;
                return out;
            },
            "values the method derived from the data (e.g. m3c2's radii)")
        .def_property_readonly("scan_changed",
                               [](const Result& r) { return r.result.scan_changed_count(); })
        .def_property_readonly("reference_changed",
                               [](const Result& r) { return r.result.reference_changed_count(); })
        .def(
            "annotate",
            [](const Result& r, const Cloud& scan) {
                return Cloud{annotate_scan(scan.cloud, r.result), ""};
            },
            py::arg("scan"),
            "the scan with change, score and the method's fields: what `detect --output` writes")
        .def(
            "annotate_reference",
            [](const Result& r, const Cloud& reference) {
                if (r.result.reference_change.empty())
                    raise_value("method " + r.method + " computed no reference side");
                if (r.result.reference_points.empty() &&
                    reference.cloud.size() != r.result.reference_change.size())
                    raise_value(reference.name("reference") + ": " +
                                std::to_string(reference.cloud.size()) +
                                " points, but the result has " +
                                std::to_string(r.result.reference_change.size()) + " entries");
                return Cloud{annotate_reference(reference.cloud, r.result), ""};
            },
            py::arg("reference"),
            "the reference with change (1 = gone), score, observed: what `detect --removed` "
            "writes");
}

}  // namespace

void bind_detect(py::module_& m) {
    bind_result(m);
    py::class_<BuiltModel>(m, "Model", "A method's model of a reference, built once, saveable.")
        .def_property_readonly("method",
                               [](const BuiltModel& b) { return std::string(b.detector->name()); })
        .def_property_readonly(
            "parameters",
            [](const BuiltModel& b) { return parameters_dict(b.detector->parameters()); })
        .def_property_readonly(
            "origin",
            [](const BuiltModel& b) { return py::array_t<double>(3, b.model->origin.data()); })
        .def_property_readonly("source", [](const BuiltModel& b) { return b.source; })
        .def("save", &save_model, py::arg("path"),
             "writes the model file (the NDT methods and gmm-sdp; others raise ValueError)")
        .def(
            "detect",
            [](const BuiltModel& b, const Cloud& scan, const py::object& scan_pose,
               const py::object& core_points, int threads) {
                return run_detect(*b.detector, &b, nullptr, scan, scan_pose, core_points, threads);
            },
            py::arg("scan"), py::kw_only(), py::arg("scan_pose") = py::none(),
            py::arg("core_points") = py::none(), py::arg("threads") = 0,
            "detect(scan, ...) with this model: as mapdiff.detect(method, None, scan, model=self)");

    py::class_<Sequence>(m, "Sequence", R"(Sequence(method, reference, *, threads=0, align='none',
         align_params=None, allow_degenerate=False, align_chain=False, n_overlap=2, evidence=-1,
         seen_in_place=-1, retire_after=0, **params)

`mapdiff sequence`, one scan at a time: the model is built once from the reference, then
detect(scan, scan_pose) judges each scan in turn, as the CLI does; ndt-class with voting
accumulates its votes over the scans, so a scan's verdict depends on those before it.
align='icp'|'ndt'|'pf' aligns each scan from scan_pose first (sequence --align; align_params as
mapdiff.align's keywords, allow_degenerate as --allow-degenerate, align_chain as --align-chain);
a scan whose alignment is not used is judged in its pose (see `alignment`). A method that
reports clusters (occupancy) has them mapped over the sortie as `sequence --n-overlap
--evidence --seen-in-place --retire-after` (negative: the forest model's saved values, else the
paper's rule; retire_after 0: never): see `confirmed`,
`last_confirmed` and `change_map`.)")
        .def(py::init(&make_sequence), py::arg("method"), py::arg("reference"), py::kw_only(),
             py::arg("threads") = 0, py::arg("align") = "none",
             py::arg("align_params") = py::none(), py::arg("allow_degenerate") = false,
             py::arg("align_chain") = false, py::arg("n_overlap") = 2, py::arg("evidence") = -1.0,
             py::arg("seen_in_place") = -1.0, py::arg("retire_after") = 0)
        .def("detect", &sequence_detect, py::arg("scan"), py::arg("scan_pose") = py::none(),
             "the next scan (scan_pose: scan -> reference, as detect's) -> Result")
        .def_property_readonly("method",
                               [](const Sequence& s) { return std::string(s.detector->name()); })
        .def_property_readonly(
            "parameters",
            [](const Sequence& s) { return parameters_dict(s.detector->parameters()); })
        .def_property_readonly(
            "voting", [](const Sequence& s) { return s.online->voting(); },
            "True for ndt-class with voting")
        .def_property_readonly(
            "scans", [](const Sequence& s) { return s.scans; }, "scans judged so far")
        .def_property_readonly("confirmed", &confirmed_list,
                               "the change clusters confirmed so far, as summary.json's "
                               "changes.confirmed: id, scan, direction, status, "
                               "supporting_scans, score, points, box_min, box_max (metres, "
                               "relative to the reference's origin)")
        .def_property_readonly(
            "last_confirmed", [](const Sequence& s) { return s.last_confirmed; },
            "the lines `mapdiff sequence` prints for the clusters the last scan confirmed")
        .def_property_readonly(
            "change_map",
            [](const Sequence& s) {
                return Cloud{s.tracks ? s.tracker->cloud() : s.map->cloud(), ""};
            },
            "the change map so far, as `sequence` writes change_map.ply: the confirmed "
            "clusters' members (fields change, gone, scan, cluster) for a method with clusters, "
            "votes for ndt-class, else the changed points (change, score, scan)")
        .def_property_readonly("alignment", &alignment_dict,
                               "the last scan's alignment (align only, else None): used, pose "
                               "(the 4x4 judged with), start, fallback (why not used), converged, "
                               "degenerate, message, fitness, rmse_m, iterations, time_ms")
        .def_property_readonly(
            "alignment_counts",
            [](const Sequence& s) {
                py::dict d;
                if (!s.aligner) return d;
                d["converged"] = s.aligner->counts().converged;
                d["degenerate_used"] = s.aligner->counts().degenerate_used;
                d["fell_back"] = s.aligner->counts().fell_back;
                return d;
            },
            "scans aligned so far: converged, degenerate_used, fell_back (empty without align)");

    m.def("methods", &methods_list,
          "every method: name, summary, source, parameters (key, type, default, unit, help), "
          "model_files, reads_free_space");
    m.def("detect", &detect, py::arg("method"), py::arg("reference"), py::arg("scan"),
          py::kw_only(), py::arg("scan_pose") = py::none(), py::arg("model") = py::none(),
          py::arg("core_points") = py::none(), py::arg("threads") = 0,
          R"(detect(method, reference, scan, *, scan_pose=None, model=None, core_points=None,
       threads=0, **params) -> Result

`mapdiff detect`: reference is a Cloud or a list of Clouds (merged), or None with model=.
scan_pose (scan -> reference frame): 4x4 array, 7 numbers x y z qx qy qz qw, or the CLI's
string; identity when None. core_points: a Cloud in the scan's frame (m3c2). params: the
method's parameters (see methods()), e.g. threshold_m=0.05. Unknown methods or parameters,
bad values and unusable clouds raise ValueError with the CLI's message.)");
    m.def("build_model", &build_model, py::arg("method"), py::arg("reference"), py::kw_only(),
          py::arg("threads") = 0,
          "build_model(method, reference, *, threads=0, **params) -> Model");
    m.def("load_model", &load_model, py::arg("method"), py::arg("path"),
          "load_model(method, path, **params) -> Model; params must match those it was built with");
}

}  // namespace mapdiff::python
