#include "mapdiff/io/scalar_columns.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <type_traits>

namespace mapdiff::io::detail {

static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float), "points must be packed x y z");

std::string quote(std::string_view token) {
    constexpr std::size_t kMax = 40;
    std::string s = "'";
    for (std::size_t i = 0; i < std::min(token.size(), kMax); ++i) {
        const auto c = static_cast<unsigned char>(token[i]);
        s.push_back(c >= 0x20 && c < 0x7f ? static_cast<char>(c) : '?');
    }
    if (token.size() > kMax) s.append("...");
    s.push_back('\'');
    return s;
}

// ---------------------------------------------------------------------------------------------
// Columns

bool has_origin(const PointCloud& cloud) {
    return cloud.origin != Eigen::Vector3d::Zero();
}

namespace {

std::string check_field_name(const std::string& name) {
    if (name.empty()) return "a field has an empty name";
    for (char c : name)
        if (static_cast<unsigned char>(c) <= 0x20 || c == 0x7f)
            return cat("field name ", quote(name), " contains whitespace or control characters");
    if (name == "x" || name == "y" || name == "z")
        return cat("a field is named '", name, "', which collides with the coordinates");
    return {};
}

}  // namespace

Expected<WriteColumns> write_columns(const PointCloud& cloud) {
    const std::size_t n = cloud.size();
    WriteColumns out;
    if (has_origin(cloud)) {
        // x block, y block, z block of world coordinates; see the origin convention.
        out.world.resize(3 * n);
        for (std::size_t i = 0; i < n; ++i) {
            const Eigen::Vector3d w = cloud.world(i);
            for (int k = 0; k < 3; ++k) out.world[k * n + i] = w[k];
        }
        const auto* base = reinterpret_cast<const std::byte*>(out.world.data());
        for (int k = 0; k < 3; ++k)
            out.columns.push_back({std::string(1, static_cast<char>('x' + k)), ScalarType::Float64,
                                   advance(base, k * n * sizeof(double)), sizeof(double)});
    } else {
        const auto* base = reinterpret_cast<const std::byte*>(cloud.points.data());
        for (int k = 0; k < 3; ++k)
            out.columns.push_back({std::string(1, static_cast<char>('x' + k)), ScalarType::Float32,
                                   advance(base, k * sizeof(float)), sizeof(Eigen::Vector3f)});
    }
    for (const Field& f : cloud.fields) {
        if (std::string problem = check_field_name(f.name); !problem.empty())
            return make_error(std::move(problem));
        for (std::size_t j = 3; j < out.columns.size(); ++j)
            if (out.columns[j].name == f.name)
                return make_error(cat("two fields are named '", f.name, "'"));
        if (f.size() != n)
            return make_error(
                cat("field '", f.name, "' has ", f.size(), " values for ", n, " points"));
        out.columns.push_back({f.name, f.type, f.bytes.data(), scalar_size(f.type)});
    }
    return out;
}

namespace {

double coordinate(const Field& f, std::size_t i) {
    if (f.type == ScalarType::Float64) return f.as<double>()[i];
    return f.as<float>()[i];
}

// Rounded centre of the bounding box of the finite points; zero when there is none.
Eigen::Vector3d rounded_center(const Field* const axis[3], std::size_t n) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    bool any = false;
    for (std::size_t i = 0; i < n; ++i) {
        const Eigen::Vector3d w(coordinate(*axis[0], i), coordinate(*axis[1], i),
                                coordinate(*axis[2], i));
        if (!w.allFinite()) continue;
        lo = lo.cwiseMin(w);
        hi = hi.cwiseMax(w);
        any = true;
    }
    if (!any) return Eigen::Vector3d::Zero();
    // Halves first: (lo + hi) overflows for coordinates near the double range.
    const Eigen::Vector3d mid = lo / 2 + hi / 2;
    return {std::round(mid.x()), std::round(mid.y()), std::round(mid.z())};
}

}  // namespace

Expected<PointCloud> cloud_from_columns(std::vector<Field> columns,
                                        const std::optional<Eigen::Vector3d>& origin) {
    const Field* axis[3] = {nullptr, nullptr, nullptr};
    for (const Field& f : columns)
        if (f.name.size() == 1 && f.name[0] >= 'x' && f.name[0] <= 'z') axis[f.name[0] - 'x'] = &f;
    for (int k = 0; k < 3; ++k) {
        const char name = static_cast<char>('x' + k);
        if (!axis[k]) {
            std::string have;
            for (const Field& f : columns) have.append(have.empty() ? "" : " ").append(f.name);
            return make_error(cat("no '", name, "' field (the file has: ", have, ")"));
        }
        if (axis[k]->type != ScalarType::Float32 && axis[k]->type != ScalarType::Float64)
            return make_error(cat("field '", name, "' is ", scalar_name(axis[k]->type),
                                  "; x y z must be float32 or float64"));
    }
    const std::size_t n = axis[0]->size();
    PointCloud cloud;
    cloud.points.resize(n);
    const bool wide =
        std::any_of(axis, axis + 3, [](const Field* f) { return f->type == ScalarType::Float64; });
    auto* dst = reinterpret_cast<std::byte*>(cloud.points.data());
    if (!wide) {
        // Float32 coordinates are the points, bit for bit.
        for (int k = 0; k < 3; ++k)
            copy_strided(advance(dst, k * sizeof(float)), sizeof(Eigen::Vector3f),
                         axis[k]->bytes.data(), sizeof(float), sizeof(float), n);
    } else {
        cloud.origin = origin ? *origin : rounded_center(axis, n);
        for (std::size_t i = 0; i < n; ++i)
            for (int k = 0; k < 3; ++k)
                cloud.points[i][k] = static_cast<float>(coordinate(*axis[k], i) - cloud.origin[k]);
    }
    for (Field& f : columns)
        if (&f != axis[0] && &f != axis[1] && &f != axis[2]) cloud.fields.push_back(std::move(f));
    cloud.width = static_cast<std::uint32_t>(n);
    cloud.height = 1;
    return cloud;
}

namespace {

template <std::size_t S>
void copy_fixed(
    std::byte* dst, std::size_t ds, const std::byte* src, std::size_t ss, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) std::memcpy(dst + i * ds, src + i * ss, S);
}

}  // namespace

void copy_strided(std::byte* dst,
                  std::size_t dst_stride,
                  const std::byte* src,
                  std::size_t src_stride,
                  std::size_t size,
                  std::size_t n) {
    // Fixed sizes let the compiler turn each memcpy into one load and store.
    switch (size) {
        case 1:
            return copy_fixed<1>(dst, dst_stride, src, src_stride, n);
        case 2:
            return copy_fixed<2>(dst, dst_stride, src, src_stride, n);
        case 4:
            return copy_fixed<4>(dst, dst_stride, src, src_stride, n);
        case 8:
            return copy_fixed<8>(dst, dst_stride, src, src_stride, n);
        default:
            for (std::size_t i = 0; i < n; ++i)
                std::memcpy(dst + i * dst_stride, src + i * src_stride, size);
    }
}

void byteswap_values(std::byte* data, std::size_t size, std::size_t n) {
    if (size < 2) return;
    for (std::size_t i = 0; i < n; ++i) std::reverse(data + i * size, data + (i + 1) * size);
}

// ---------------------------------------------------------------------------------------------
// Text

namespace {
bool is_space(char c) {
    return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\v' || c == '\f';
}
}  // namespace

std::string_view next_token(std::string_view& s) {
    std::size_t b = 0;
    while (b < s.size() && is_space(s[b])) ++b;
    std::size_t e = b;
    while (e < s.size() && !is_space(s[e])) ++e;
    const std::string_view token = s.substr(b, e - b);
    s.remove_prefix(e);
    return token;
}

std::vector<std::string_view> split_tokens(std::string_view s) {
    std::vector<std::string_view> tokens;
    for (std::string_view t = next_token(s); !t.empty(); t = next_token(s)) tokens.push_back(t);
    return tokens;
}

namespace {

// from_chars rejects a leading '+', which other writers emit.
bool strip_plus(std::string_view& token) {
    if (token.empty() || token[0] != '+') return true;
    token.remove_prefix(1);
    return !token.empty() && token[0] != '+' && token[0] != '-';
}

template <class T>
bool parse_int(std::string_view token, std::byte* out) {
    if (!strip_plus(token)) return false;
    T v{};
    const char* end = token.data() + token.size();
    const auto [p, ec] = std::from_chars(token.data(), end, v);
    if (ec != std::errc() || p != end) return false;
    std::memcpy(out, &v, sizeof(T));
    return true;
}

template <class T>
bool parse_float(std::string_view token, T& v) {
    if (!strip_plus(token)) return false;
    const char* end = token.data() + token.size();
    const auto [p, ec] = std::from_chars(token.data(), end, v);
    if (p != end) return false;
    if (ec == std::errc::result_out_of_range) {
        // Overflow or underflow: take the C library's +-inf or (sub)normal instead of failing.
        const std::string copy(token);
        v = std::is_same_v<T, float> ? std::strtof(copy.c_str(), nullptr)
                                     : std::strtod(copy.c_str(), nullptr);
        return true;
    }
    return ec == std::errc();
}

template <class T>
bool parse_float_into(std::string_view token, std::byte* out) {
    T v{};
    if (!parse_float(token, v)) return false;
    std::memcpy(out, &v, sizeof(T));
    return true;
}

template <class T>
void append_value(std::string& out, const std::byte* p) {
    T v;
    std::memcpy(&v, p, sizeof(T));
    char buf[64];
    std::to_chars_result r;
    if constexpr (std::is_floating_point_v<T>) {
        // Shortest text that reads back to the same bits; plain digits ("500000", not "5e+05")
        // across the usual range of coordinates, scientific outside it.
        const T a = std::abs(v);
        const bool plain = a >= T(1e-4) && a < T(1e15);
        r = plain ? std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::fixed)
                  : std::to_chars(buf, buf + sizeof(buf), v);
    } else {
        r = std::to_chars(buf, buf + sizeof(buf), v);
    }
    out.append(buf, r.ptr);
}

}  // namespace

bool parse_scalar(std::string_view token, ScalarType type, std::byte* out) {
    switch (type) {
        case ScalarType::Int8:
            return parse_int<std::int8_t>(token, out);
        case ScalarType::UInt8:
            return parse_int<std::uint8_t>(token, out);
        case ScalarType::Int16:
            return parse_int<std::int16_t>(token, out);
        case ScalarType::UInt16:
            return parse_int<std::uint16_t>(token, out);
        case ScalarType::Int32:
            return parse_int<std::int32_t>(token, out);
        case ScalarType::UInt32:
            return parse_int<std::uint32_t>(token, out);
        case ScalarType::Int64:
            return parse_int<std::int64_t>(token, out);
        case ScalarType::UInt64:
            return parse_int<std::uint64_t>(token, out);
        case ScalarType::Float32:
            return parse_float_into<float>(token, out);
        case ScalarType::Float64:
            return parse_float_into<double>(token, out);
    }
    return false;
}

bool parse_double(std::string_view token, double& out) {
    return parse_float(token, out);
}

bool parse_uint(std::string_view token, std::uint64_t& out) {
    return parse_int<std::uint64_t>(token, reinterpret_cast<std::byte*>(&out));
}

void append_scalar(std::string& out, ScalarType type, const std::byte* value) {
    switch (type) {
        case ScalarType::Int8:
            return append_value<std::int8_t>(out, value);
        case ScalarType::UInt8:
            return append_value<std::uint8_t>(out, value);
        case ScalarType::Int16:
            return append_value<std::int16_t>(out, value);
        case ScalarType::UInt16:
            return append_value<std::uint16_t>(out, value);
        case ScalarType::Int32:
            return append_value<std::int32_t>(out, value);
        case ScalarType::UInt32:
            return append_value<std::uint32_t>(out, value);
        case ScalarType::Int64:
            return append_value<std::int64_t>(out, value);
        case ScalarType::UInt64:
            return append_value<std::uint64_t>(out, value);
        case ScalarType::Float32:
            return append_value<float>(out, value);
        case ScalarType::Float64:
            return append_value<double>(out, value);
    }
}

void append_double(std::string& out, double value) {
    append_value<double>(out, reinterpret_cast<const std::byte*>(&value));
}

// ---------------------------------------------------------------------------------------------
// Origin and viewpoint

std::optional<Eigen::Vector3d> parse_origin_comment(std::string_view text) {
    const auto t = split_tokens(text);
    if (t.size() != 5 || t[0] != "mapdiff" || t[1] != "origin") return std::nullopt;
    Eigen::Vector3d o;
    for (int k = 0; k < 3; ++k)
        if (!parse_double(t[2 + k], o[k]) || !std::isfinite(o[k])) return std::nullopt;
    return o;
}

std::string origin_comment(const Eigen::Vector3d& origin) {
    std::string s = "mapdiff origin";
    for (int k = 0; k < 3; ++k) {
        s.push_back(' ');
        append_double(s, origin[k]);
    }
    return s;
}

Expected<std::optional<Eigen::Isometry3d>> pose_from_viewpoint(const Viewpoint& v) {
    for (double x : v)
        if (!std::isfinite(x)) return make_error("VIEWPOINT has a non-finite value");
    const Eigen::Vector3d t(v[0], v[1], v[2]);
    Eigen::Quaterniond q(v[3], v[4], v[5], v[6]);
    const double norm = q.norm();
    if (!(norm > 1e-12)) return make_error("VIEWPOINT quaternion (qw qx qy qz) has zero length");
    q.coeffs() /= norm;
    const bool identity_rotation = std::abs(std::abs(q.w()) - 1.0) < 1e-15;
    if (t == Eigen::Vector3d::Zero() && identity_rotation)
        return std::optional<Eigen::Isometry3d>{};
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = q.toRotationMatrix();
    pose.translation() = t;
    return std::optional<Eigen::Isometry3d>(pose);
}

Viewpoint viewpoint_from_pose(const std::optional<Eigen::Isometry3d>& pose) {
    if (!pose) return {0, 0, 0, 1, 0, 0, 0};
    Eigen::Quaterniond q(Eigen::Matrix3d(pose->linear()));
    if (q.w() < 0) q.coeffs() = -q.coeffs();  // one canonical sign of the same rotation
    const Eigen::Vector3d t = pose->translation();
    return {t.x(), t.y(), t.z(), q.w(), q.x(), q.y(), q.z()};
}

void append_viewpoint(std::string& out, const Viewpoint& v) {
    for (std::size_t i = 0; i < v.size(); ++i) {
        if (i) out.push_back(' ');
        append_double(out, v[i]);
    }
}

}  // namespace mapdiff::io::detail
