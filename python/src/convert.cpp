#include "convert.hpp"

#include <cmath>
#include <cstring>
#include <vector>

#include "mapdiff/io/pose_io.hpp"

namespace mapdiff::python {

void raise_value(const std::string& message) {
    PyErr_SetString(PyExc_ValueError, message.c_str());
    throw py::error_already_set();
}

void raise_os(const std::string& message, const std::filesystem::path& path) {
    std::error_code ec;
    PyObject* type = std::filesystem::exists(path, ec) ? PyExc_OSError : PyExc_FileNotFoundError;
    PyErr_SetString(type, message.c_str());
    throw py::error_already_set();
}

void raise_runtime(const std::string& message) {
    PyErr_SetString(PyExc_RuntimeError, message.c_str());
    throw py::error_already_set();
}

Settings settings_from(const py::kwargs& kwargs) {
    Settings settings;
    const py::object numpy_scalar = py::module_::import("numpy").attr("generic");
    for (const auto& [k, item] : kwargs) {
        const std::string key = py::str(k);
        // A numpy scalar (np.float64(0.2), np.int32(3)) as the Python number it holds.
        const py::object v = py::isinstance(item, numpy_scalar)
                                 ? item.attr("item")()
                                 : py::reinterpret_borrow<py::object>(item);
        // bool before int: Python's bool is an int.
        if (py::isinstance<py::bool_>(v))
            settings.emplace_back(key, v.cast<bool>() ? "true" : "false");
        else if (py::isinstance<py::int_>(v) || py::isinstance<py::float_>(v) ||
                 py::isinstance<py::str>(v))
            settings.emplace_back(key, py::str(v).cast<std::string>());
        else
            raise_value("parameter '" + key + "' must be a number, bool or string");
    }
    return settings;
}

Eigen::Isometry3d pose_from(const py::object& pose, const std::string& what) {
    if (pose.is_none()) return Eigen::Isometry3d::Identity();
    if (py::isinstance<py::str>(pose))
        return value_or_raise(io::parse_pose(pose.cast<std::string>()), what);
    const auto values =
        py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(pose);
    if (!values) raise_value(what + ": expected a 4x4 array, 7 numbers or a string");
    const std::span<const double> flat(values.data(), static_cast<std::size_t>(values.size()));
    return value_or_raise(io::pose_from_values(flat, what));
}

py::array_t<double> matrix_array(const Eigen::Isometry3d& pose) {
    py::array_t<double> out({4, 4});
    auto m = out.mutable_unchecked<2>();
    for (int i = 0; i < 4; ++i)
        for (int j = 0; j < 4; ++j) m(i, j) = pose.matrix()(i, j);
    return out;
}

namespace {

template <class T>
py::array typed_array(const Field& field) {
    py::array_t<T> out(static_cast<py::ssize_t>(field.size()));
    if (!field.bytes.empty())
        std::memcpy(out.mutable_data(), field.bytes.data(), field.bytes.size());
    return out;
}

// Tries each supported element type; true when `values` had one of them.
template <class T, class... Rest>
bool fill_field(Field& field, const py::array& values) {
    if (py::isinstance<py::array_t<T>>(values)) {
        const auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(values);
        field.type = scalar_type_of<T>();
        field.bytes.resize(static_cast<std::size_t>(a.size()) * sizeof(T));
        if (a.size() > 0) std::memcpy(field.bytes.data(), a.data(), field.bytes.size());
        return true;
    }
    if constexpr (sizeof...(Rest) > 0)
        return fill_field<Rest...>(field, values);
    else
        return false;
}

}  // namespace

py::array field_array(const Field& field) {
    switch (field.type) {
        case ScalarType::Int8:
            return typed_array<std::int8_t>(field);
        case ScalarType::UInt8:
            return typed_array<std::uint8_t>(field);
        case ScalarType::Int16:
            return typed_array<std::int16_t>(field);
        case ScalarType::UInt16:
            return typed_array<std::uint16_t>(field);
        case ScalarType::Int32:
            return typed_array<std::int32_t>(field);
        case ScalarType::UInt32:
            return typed_array<std::uint32_t>(field);
        case ScalarType::Int64:
            return typed_array<std::int64_t>(field);
        case ScalarType::UInt64:
            return typed_array<std::uint64_t>(field);
        case ScalarType::Float32:
            return typed_array<float>(field);
        case ScalarType::Float64:
            return typed_array<double>(field);
    }
    raise_runtime("field '" + field.name + "' has an unknown scalar type");
}

Field field_from(const std::string& name, const py::array& values) {
    if (values.ndim() != 1)
        raise_value("field '" + name + "': expected a 1-D array, got " +
                    std::to_string(values.ndim()) + " dimensions");
    Field field;
    field.name = name;
    // Booleans become uint8 0/1, the type of the change fields.
    if (values.dtype().kind() == 'b')
        return field_from(name, py::array_t<std::uint8_t>::ensure(values.attr("astype")("uint8")));
    if (!fill_field<std::int8_t, std::uint8_t, std::int16_t, std::uint16_t, std::int32_t,
                    std::uint32_t, std::int64_t, std::uint64_t, float, double>(field, values))
        raise_value("field '" + name + "': dtype " + py::str(values.dtype()).cast<std::string>() +
                    " is not supported (int8 to uint64, float32, float64, bool)");
    return field;
}

py::array_t<double> world_points(std::span<const Eigen::Vector3f> points,
                                 const Eigen::Vector3d& origin) {
    py::array_t<double> out({static_cast<py::ssize_t>(points.size()), py::ssize_t{3}});
    auto a = out.mutable_unchecked<2>();
    for (std::size_t i = 0; i < points.size(); ++i) {
        const Eigen::Vector3d w = origin + points[i].cast<double>();
        for (int k = 0; k < 3; ++k) a(static_cast<py::ssize_t>(i), k) = w[k];
    }
    return out;
}

}  // namespace mapdiff::python
