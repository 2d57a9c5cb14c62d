// mapdiff.Cloud, read_cloud and write_cloud: point clouds as numpy arrays.

#include <pybind11/stl.h>
#include <unistd.h>

#include <cmath>
#include <cstring>

#include "bindings.hpp"
#include "convert.hpp"
#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/octomap_io.hpp"

namespace mapdiff::python {

namespace {

// float32 positions keep about 7 digits: far from the origin (UTM, ECEF) an origin near the data
// keeps their millimetres. Chosen only when the caller gives none, per axis, by the text
// reader's rule (io/text.cpp): the rounded centre of an axis whose values exceed 10 km.
constexpr double kAutoOriginBeyondM = 1e4;

Eigen::Vector3d auto_origin(const py::detail::unchecked_reference<double, 2>& p) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
    for (py::ssize_t i = 0; i < p.shape(0); ++i)
        for (int k = 0; k < 3; ++k)
            if (std::isfinite(p(i, k))) {
                lo[k] = std::min(lo[k], p(i, k));
                hi[k] = std::max(hi[k], p(i, k));
            }
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k)
        if (lo[k] <= hi[k] && std::max(std::abs(lo[k]), std::abs(hi[k])) > kAutoOriginBeyondM)
            origin[k] = std::round(0.5 * (lo[k] + hi[k]));
    return origin;
}

using PointsArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

PointsArray points_array(const py::object& points) {
    auto a = PointsArray::ensure(points);
    if (!a || a.ndim() != 2 || a.shape(1) != 3)
        raise_value("points: expected an (N, 3) array of coordinates");
    return a;
}

// World coordinates into float32 offsets from `cloud.origin`; fields must match the new count.
void set_points(PointCloud& cloud, const PointsArray& a) {
    const auto p = a.unchecked<2>();
    const auto n = static_cast<std::size_t>(p.shape(0));
    for (const Field& f : cloud.fields)
        if (f.size() != n)
            raise_value("points: " + std::to_string(n) + " points, but field '" + f.name +
                        "' has " + std::to_string(f.size()) + " values (set fields to match)");
    cloud.points.resize(n);
    for (std::size_t i = 0; i < n; ++i)
        for (int k = 0; k < 3; ++k)
            cloud.points[i][k] =
                static_cast<float>(p(static_cast<py::ssize_t>(i), k) - cloud.origin[k]);
    cloud.width = static_cast<std::uint32_t>(n);
    cloud.height = 1;
}

void set_field(PointCloud& cloud, const std::string& name, const py::array& values) {
    Field f = field_from(name, values);
    if (f.size() != cloud.size())
        raise_value("field '" + name + "': " + std::to_string(f.size()) + " values for " +
                    std::to_string(cloud.size()) + " points");
    if (Field* existing = cloud.field(name))
        *existing = std::move(f);
    else
        cloud.fields.push_back(std::move(f));
}

Cloud make_cloud(const py::object& points,
                 const py::object& fields,
                 const py::object& origin,
                 const py::object& sensor_pose) {
    Cloud c;
    if (!points.is_none()) {
        const PointsArray a = points_array(points);
        if (origin.is_none()) {
            c.cloud.origin = auto_origin(a.unchecked<2>());
        } else {
            const auto o = py::array_t<double, py::array::forcecast>::ensure(origin);
            if (!o || o.size() != 3) raise_value("origin: expected 3 numbers");
            c.cloud.origin = Eigen::Vector3d(o.at(0), o.at(1), o.at(2));
        }
        set_points(c.cloud, a);
    }
    if (!fields.is_none())
        for (const auto& [k, v] : fields.cast<py::dict>())
            set_field(c.cloud, py::str(k), py::array::ensure(v));
    if (!sensor_pose.is_none()) c.cloud.sensor_pose = pose_from(sensor_pose, "sensor_pose");
    return c;
}

py::dict fields_dict(const PointCloud& cloud) {
    py::dict out;
    for (const Field& f : cloud.fields) out[py::str(f.name)] = field_array(f);
    return out;
}

Cloud read(const std::string& path, bool free_space) {
    Expected<PointCloud> cloud = make_error("");
    {
        py::gil_scoped_release release;
        cloud = free_space && io::is_octomap_path(path) ? io::read_octomap(path, true)
                                                        : io::read_cloud(path);
    }
    if (!cloud) {
        std::error_code ec;
        if (!std::filesystem::exists(path, ec)) raise_os(cloud.error().message, path);
        raise_value(cloud.error().message);
    }
    return Cloud{std::move(cloud).value(), path};
}

io::Encoding encoding_from(const std::string& name) {
    if (name == "binary") return io::Encoding::Binary;
    if (name == "ascii") return io::Encoding::Ascii;
    if (name == "binary_compressed") return io::Encoding::BinaryCompressed;
    if (name == "binary_big_endian") return io::Encoding::BinaryBigEndian;
    raise_value("encoding '" + name +
                "': expected binary, ascii, binary_compressed or binary_big_endian");
}

void write(const std::string& path, const Cloud& c, const std::string& encoding, int precision) {
    io::WriteOptions options;
    options.encoding = encoding_from(encoding);
    options.ascii_precision = precision;
    Expected<void> written;
    {
        py::gil_scoped_release release;
        written = io::write_cloud(path, c.cloud, options);
    }
    if (written) return;
    // A folder that is missing or read-only is the file system's fault; anything else (the
    // extension, a field the format cannot hold) the input's.
    std::filesystem::path dir = std::filesystem::path(path).parent_path();
    if (dir.empty()) dir = ".";
    std::error_code ec;
    if (!std::filesystem::is_directory(dir, ec) || ::access(dir.c_str(), W_OK) != 0)
        raise_os(written.error().message, dir);
    raise_value(written.error().message);
}

std::string repr(const Cloud& c) {
    std::string out = "<mapdiff.Cloud " + std::to_string(c.cloud.size()) + " points";
    if (!c.cloud.fields.empty()) {
        out += ", fields";
        for (const Field& f : c.cloud.fields) out.append(" ").append(f.name);
    }
    if (!c.source.empty()) out += ", from " + c.source;
    return out + ">";
}

}  // namespace

void bind_cloud(py::module_& m) {
    py::class_<Cloud>(m, "Cloud", R"(A point cloud: positions, named per-point fields, an origin.

Positions are stored as float32 offsets from a float64 origin (as every mapdiff reader
keeps them), so UTM-size coordinates keep their millimetres. `points` gives and takes world
coordinates (origin + offset) as an (N, 3) float64 array.)")
        .def(py::init(&make_cloud), py::arg("points") = py::none(), py::arg("fields") = py::none(),
             py::arg("origin") = py::none(), py::arg("sensor_pose") = py::none(),
             R"(Cloud(points, fields=None, origin=None, sensor_pose=None)

points: (N, 3) world coordinates. fields: dict of name -> 1-D array of N values (int8 to
uint64, float32, float64; bool becomes uint8). origin: the offset the float32 positions are
kept relative to; by default 0, or on an axis whose coordinates go beyond 10 km the rounded
centre of their range (as the text reader chooses it). sensor_pose: 4x4 sensor -> world, when known (rays).)")
        .def("__len__", [](const Cloud& c) { return c.cloud.size(); })
        .def("__repr__", &repr)
        .def_property(
            "points", [](const Cloud& c) { return world_points(c.cloud.points, c.cloud.origin); },
            [](Cloud& c, const py::object& p) { set_points(c.cloud, points_array(p)); },
            "(N, 3) float64 world coordinates (a copy); assigning keeps the origin")
        .def_property_readonly(
            "local_points",
            [](const Cloud& c) {
                py::array_t<float> out({static_cast<py::ssize_t>(c.cloud.size()), py::ssize_t{3}});
                if (!c.cloud.empty())
                    std::memcpy(out.mutable_data(), c.cloud.points.data(),
                                c.cloud.size() * 3 * sizeof(float));
                return out;
            },
            "(N, 3) float32 positions relative to origin, exactly as stored (a copy)")
        .def_property_readonly(
            "origin", [](const Cloud& c) { return py::array_t<double>(3, c.cloud.origin.data()); },
            "(3,) float64: world = origin + local_points")
        .def_property_readonly(
            "fields", [](const Cloud& c) { return fields_dict(c.cloud); },
            "dict of field name -> array (copies), in file order")
        .def(
            "field",
            [](const Cloud& c, const std::string& name) {
                const Field* f = c.cloud.field(name);
                if (!f) throw py::key_error(name);
                return field_array(*f);
            },
            py::arg("name"), "one field's values (a copy); KeyError when absent")
        .def(
            "set_field",
            [](Cloud& c, const std::string& name, const py::array& values) {
                set_field(c.cloud, name, values);
            },
            py::arg("name"), py::arg("values"), "adds or replaces a field of N values")
        .def(
            "remove_field",
            [](Cloud& c, const std::string& name) {
                std::erase_if(c.cloud.fields, [&](const Field& f) { return f.name == name; });
            },
            py::arg("name"))
        .def_property(
            "sensor_pose",
            [](const Cloud& c) -> py::object {
                if (!c.cloud.sensor_pose) return py::none();
                return matrix_array(*c.cloud.sensor_pose);
            },
            [](Cloud& c, const py::object& pose) {
                if (pose.is_none())
                    c.cloud.sensor_pose.reset();
                else
                    c.cloud.sensor_pose = pose_from(pose, "sensor_pose");
            },
            "4x4 sensor -> world (PCD VIEWPOINT, PLY viewpoint), or None")
        .def_property_readonly("width", [](const Cloud& c) { return c.cloud.width; })
        .def_property_readonly(
            "height", [](const Cloud& c) { return c.cloud.height; },
            "rows of an organized cloud (RGB-D frames); 1 otherwise")
        .def_property_readonly(
            "source", [](const Cloud& c) { return c.source; },
            "the file it was read from ('' when made here): errors name it")
        .def_property_readonly(
            "metadata", [](const Cloud& c) { return c.cloud.metadata; },
            "format details a writer reuses, e.g. ('las.scale', ...)")
        .def("copy", [](const Cloud& c) { return c; });

    m.def("read_cloud", &read, py::arg("path"), py::arg("free_space") = false,
          R"(Reads PCD, PLY, LAS, XYZ/CSV/TXT, KITTI .bin, or an OctoMap (.bt, .ot: its occupied
leaves; with free_space=True also its free leaves, as `detect --method occupancy` reads
them). FileNotFoundError when missing, ValueError when malformed; the message names the file.)");
    m.def("write_cloud", &write, py::arg("path"), py::arg("cloud"), py::arg("encoding") = "binary",
          py::arg("ascii_precision") = 9,
          R"(Writes the cloud in the format of the extension, atomically (a temporary name,
then renamed). encoding: binary, ascii, binary_compressed (PCD), binary_big_endian (PLY).)");
}

}  // namespace mapdiff::python
