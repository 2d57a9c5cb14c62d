#pragma once
// The bindings' plumbing: clouds as numpy arrays, poses, keyword settings, and library errors as
// Python exceptions carrying the message the CLI prints.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <string>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"
#include "mapdiff/methods/params.hpp"

namespace mapdiff::python {

namespace py = pybind11;

// A cloud as Python sees it: the library's PointCloud plus the file it was read from, so that
// errors name the file as the CLI's do ("" for a cloud made in Python).
struct Cloud {
    PointCloud cloud;
    std::string source;
    // The name errors use: the file, or `role` ("reference", "scan") for an in-memory cloud.
    std::string name(const std::string& role) const { return source.empty() ? role : source; }
};

// Exception classes by what went wrong: the input (ValueError), the file system (OSError, and
// FileNotFoundError when the file is missing), or mapdiff itself (RuntimeError).
[[noreturn]] void raise_value(const std::string& message);
[[noreturn]] void raise_os(const std::string& message, const std::filesystem::path& path);
[[noreturn]] void raise_runtime(const std::string& message);

// Unwraps an Expected, raising ValueError with the message (prefixed when `prefix` is given).
template <class T>
T value_or_raise(Expected<T> e, const std::string& prefix = "") {
    if (!e) raise_value(prefix.empty() ? e.error().message : prefix + ": " + e.error().message);
    return std::move(e).value();
}

// Keyword arguments as the CLI's --set key=value pairs: bool as true/false, int, float (Python's
// shortest round-trip repr), str; anything else is a ValueError naming the key.
Settings settings_from(const py::kwargs& kwargs);

// A pose: None (identity), a 4x4 or 3x4 array, 7 numbers (x y z qx qy qz qw), or a string
// (the CLI's --scan-pose: seven numbers or a matrix file). `what` starts the error message.
Eigen::Isometry3d pose_from(const py::object& pose, const std::string& what);
py::array_t<double> matrix_array(const Eigen::Isometry3d& pose);

// One field as a numpy array of its own dtype (a copy), and back.
py::array field_array(const Field& field);
Field field_from(const std::string& name, const py::array& values);

// (N, 3) float64 arrays of world coordinates: origin + points.
py::array_t<double> world_points(std::span<const Eigen::Vector3f> points,
                                 const Eigen::Vector3d& origin);

}  // namespace mapdiff::python
