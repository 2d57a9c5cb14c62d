#include "mapdiff/core/point_cloud.hpp"

#include <cmath>
#include <sstream>

namespace mapdiff {

std::size_t scalar_size(ScalarType type) {
    switch (type) {
        case ScalarType::Int8:
        case ScalarType::UInt8:
            return 1;
        case ScalarType::Int16:
        case ScalarType::UInt16:
            return 2;
        case ScalarType::Int32:
        case ScalarType::UInt32:
        case ScalarType::Float32:
            return 4;
        case ScalarType::Int64:
        case ScalarType::UInt64:
        case ScalarType::Float64:
            return 8;
    }
    return 1;
}

std::string_view scalar_name(ScalarType type) {
    switch (type) {
        case ScalarType::Int8:
            return "int8";
        case ScalarType::UInt8:
            return "uint8";
        case ScalarType::Int16:
            return "int16";
        case ScalarType::UInt16:
            return "uint16";
        case ScalarType::Int32:
            return "int32";
        case ScalarType::UInt32:
            return "uint32";
        case ScalarType::Int64:
            return "int64";
        case ScalarType::UInt64:
            return "uint64";
        case ScalarType::Float32:
            return "float32";
        case ScalarType::Float64:
            return "float64";
    }
    return "?";
}

Field::Field(std::string field_name, ScalarType field_type, std::size_t count)
    : name(std::move(field_name)), type(field_type), bytes(count * scalar_size(field_type)) {}

namespace {
template <class T>
T load(const std::byte* p) {
    T v;
    std::memcpy(&v, p, sizeof(T));
    return v;
}
template <class T>
void store(std::byte* p, double value) {
    const T v = static_cast<T>(value);
    std::memcpy(p, &v, sizeof(T));
}
}  // namespace

double Field::get(std::size_t i) const {
    const std::byte* p = bytes.data() + i * scalar_size(type);
    switch (type) {
        case ScalarType::Int8:
            return load<std::int8_t>(p);
        case ScalarType::UInt8:
            return load<std::uint8_t>(p);
        case ScalarType::Int16:
            return load<std::int16_t>(p);
        case ScalarType::UInt16:
            return load<std::uint16_t>(p);
        case ScalarType::Int32:
            return load<std::int32_t>(p);
        case ScalarType::UInt32:
            return load<std::uint32_t>(p);
        case ScalarType::Int64:
            return static_cast<double>(load<std::int64_t>(p));
        case ScalarType::UInt64:
            return static_cast<double>(load<std::uint64_t>(p));
        case ScalarType::Float32:
            return load<float>(p);
        case ScalarType::Float64:
            return load<double>(p);
    }
    return 0.0;
}

void Field::set(std::size_t i, double value) {
    std::byte* p = bytes.data() + i * scalar_size(type);
    switch (type) {
        case ScalarType::Int8:
            store<std::int8_t>(p, value);
            break;
        case ScalarType::UInt8:
            store<std::uint8_t>(p, value);
            break;
        case ScalarType::Int16:
            store<std::int16_t>(p, value);
            break;
        case ScalarType::UInt16:
            store<std::uint16_t>(p, value);
            break;
        case ScalarType::Int32:
            store<std::int32_t>(p, value);
            break;
        case ScalarType::UInt32:
            store<std::uint32_t>(p, value);
            break;
        case ScalarType::Int64:
            store<std::int64_t>(p, value);
            break;
        case ScalarType::UInt64:
            store<std::uint64_t>(p, value);
            break;
        case ScalarType::Float32:
            store<float>(p, value);
            break;
        case ScalarType::Float64:
            store<double>(p, value);
            break;
    }
}

std::optional<Eigen::Vector3d> parse_position(const std::string& text) {
    std::istringstream in(text);
    Eigen::Vector3d v;
    if (!(in >> v.x() >> v.y() >> v.z())) return std::nullopt;
    std::string rest;
    if (in >> rest || !v.allFinite()) return std::nullopt;
    return v;
}

Eigen::Vector3f sensor_position(const PointCloud& cloud) {
    const Eigen::Vector3d world = cloud.sensor_pose
                                      ? Eigen::Vector3d(cloud.sensor_pose->translation())
                                      : Eigen::Vector3d::Zero();
    return (world - cloud.origin).cast<float>();
}

Field* PointCloud::field(std::string_view name) {
    for (auto& f : fields)
        if (f.name == name) return &f;
    return nullptr;
}

const Field* PointCloud::field(std::string_view name) const {
    for (const auto& f : fields)
        if (f.name == name) return &f;
    return nullptr;
}

Field& PointCloud::add_field(const std::string& name, ScalarType type) {
    if (Field* existing = field(name)) {
        *existing = Field(name, type, size());
        return *existing;
    }
    fields.emplace_back(name, type, size());
    return fields.back();
}

const std::string* PointCloud::meta(std::string_view key) const {
    for (const auto& [k, v] : metadata)
        if (k == key) return &v;
    return nullptr;
}

void PointCloud::set_meta(const std::string& key, const std::string& value) {
    for (auto& [k, v] : metadata)
        if (k == key) {
            v = value;
            return;
        }
    metadata.emplace_back(key, value);
}

void PointCloud::resize(std::size_t count) {
    points.resize(count, Eigen::Vector3f::Zero());
    for (auto& f : fields) f.resize(count);
    width = static_cast<std::uint32_t>(count);
    height = 1;
}

std::size_t count_nonfinite(const PointCloud& cloud) {
    std::size_t n = 0;
    for (const auto& p : cloud.points) n += !is_finite(p);
    return n;
}

std::string check_consistency(const PointCloud& cloud) {
    for (const auto& f : cloud.fields)
        if (f.size() != cloud.size())
            return "field '" + f.name + "' has " + std::to_string(f.size()) + " values for " +
                   std::to_string(cloud.size()) + " points";
    if (cloud.organized() && static_cast<std::size_t>(cloud.width) * cloud.height != cloud.size())
        return "organized shape " + std::to_string(cloud.width) + "x" +
               std::to_string(cloud.height) + " does not match " + std::to_string(cloud.size()) +
               " points";
    return {};
}

PointCloud select(const PointCloud& cloud, std::span<const std::size_t> indices) {
    PointCloud out;
    out.origin = cloud.origin;
    out.sensor_pose = cloud.sensor_pose;
    out.points.reserve(indices.size());
    for (std::size_t i : indices) out.points.push_back(cloud.points[i]);
    for (const auto& f : cloud.fields) {
        Field g(f.name, f.type, indices.size());
        const std::size_t w = scalar_size(f.type);
        for (std::size_t k = 0; k < indices.size(); ++k)
            std::memcpy(g.bytes.data() + k * w, f.bytes.data() + indices[k] * w, w);
        out.fields.push_back(std::move(g));
    }
    out.width = static_cast<std::uint32_t>(indices.size());
    return out;
}

}  // namespace mapdiff
