#pragma once
// PointCloud: float32 positions relative to a double-precision origin, plus any number of named
// per-point scalar fields kept byte-exact through read and write.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace mapdiff {

enum class ScalarType : std::uint8_t {
    Int8,
    UInt8,
    Int16,
    UInt16,
    Int32,
    UInt32,
    Int64,
    UInt64,
    Float32,
    Float64
};

std::size_t scalar_size(ScalarType type);
std::string_view scalar_name(ScalarType type);  // "int8" ... "float64"

template <class T>
constexpr ScalarType scalar_type_of();
template <>
constexpr ScalarType scalar_type_of<std::int8_t>() {
    return ScalarType::Int8;
}
template <>
constexpr ScalarType scalar_type_of<std::uint8_t>() {
    return ScalarType::UInt8;
}
template <>
constexpr ScalarType scalar_type_of<std::int16_t>() {
    return ScalarType::Int16;
}
template <>
constexpr ScalarType scalar_type_of<std::uint16_t>() {
    return ScalarType::UInt16;
}
template <>
constexpr ScalarType scalar_type_of<std::int32_t>() {
    return ScalarType::Int32;
}
template <>
constexpr ScalarType scalar_type_of<std::uint32_t>() {
    return ScalarType::UInt32;
}
template <>
constexpr ScalarType scalar_type_of<std::int64_t>() {
    return ScalarType::Int64;
}
template <>
constexpr ScalarType scalar_type_of<std::uint64_t>() {
    return ScalarType::UInt64;
}
template <>
constexpr ScalarType scalar_type_of<float>() {
    return ScalarType::Float32;
}
template <>
constexpr ScalarType scalar_type_of<double>() {
    return ScalarType::Float64;
}

// One scalar per point, stored in the type the source file used so that a round trip is exact.
// Conventional names: intensity, rgb (packed, as PCD), red/green/blue, time, ring,
// normal_x/normal_y/normal_z, change, score. Multi-element PCD fields become name_0..name_{k-1}.
struct Field {
    std::string name;
    ScalarType type = ScalarType::Float32;
    std::vector<std::byte> bytes;

    Field() = default;
    Field(std::string field_name, ScalarType field_type, std::size_t count);

    std::size_t size() const { return bytes.size() / scalar_size(type); }
    void resize(std::size_t count) { bytes.resize(count * scalar_size(type)); }
    double get(std::size_t i) const;
    void set(std::size_t i, double value);  // converted to the field's type

    template <class T>
    std::span<T> as() {
        return {reinterpret_cast<T*>(bytes.data()), bytes.size() / sizeof(T)};
    }
    template <class T>
    std::span<const T> as() const {
        return {reinterpret_cast<const T*>(bytes.data()), bytes.size() / sizeof(T)};
    }
};

struct PointCloud {
    std::vector<Eigen::Vector3f> points;               // relative to origin
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // world = origin + point, in double
    std::vector<Field> fields;
    std::optional<Eigen::Isometry3d> sensor_pose;  // sensor frame -> world frame, when known
    std::uint32_t width = 0;   // organized clouds: width x height == size(), NaN points kept
    std::uint32_t height = 1;  // in place; unorganized clouds have height 1
    // Format details a writer may reuse for a faithful round trip (e.g. "las.scale",
    // "las.version").
    std::vector<std::pair<std::string, std::string>> metadata;

    std::size_t size() const { return points.size(); }
    bool empty() const { return points.empty(); }
    bool organized() const { return height > 1; }

    Field* field(std::string_view name);
    const Field* field(std::string_view name) const;
    // Adds (or replaces) a zero-filled field with one value per point.
    Field& add_field(const std::string& name, ScalarType type);

    Eigen::Vector3d world(std::size_t i) const { return origin + points[i].cast<double>(); }
    const std::string* meta(std::string_view key) const;
    void set_meta(const std::string& key, const std::string& value);

    // Resizes points and every field; unorganizes the cloud.
    void resize(std::size_t count);
};

// Inline: the per-point loops of the methods call it for every point (out of line it was 26 M
// instructions of the occupancy goal case's 1,755 M, docs/benchmarks.md Round 4).
inline bool is_finite(const Eigen::Vector3f& p) {
    return std::isfinite(p.x()) && std::isfinite(p.y()) && std::isfinite(p.z());
}
std::size_t count_nonfinite(const PointCloud& cloud);
// The sensor position of a cloud in its own coordinates (relative to its origin): the sensor
// pose's translation, or the frame origin when it has none.
Eigen::Vector3f sensor_position(const PointCloud& cloud);
// A position written "x y z" (three finite numbers, nothing else), as methods take a sensor
// origin in their parameters; nullopt otherwise.
std::optional<Eigen::Vector3d> parse_position(const std::string& text);
// Empty when consistent; otherwise names the first inconsistency (field size, organized shape).
std::string check_consistency(const PointCloud& cloud);

// The points (and fields) at the given indices, in that order.
PointCloud select(const PointCloud& cloud, std::span<const std::size_t> indices);

}  // namespace mapdiff
