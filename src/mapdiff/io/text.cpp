// Text point clouds (.xyz .txt .csv .asc .pts) and KITTI Velodyne .bin.
//
// Text: one point per line, values separated by commas, semicolons, or runs of spaces/tabs
// (detected from the first data line; spaces around commas are fine). An optional header line
// names the columns: a first line with non-numeric tokens, CloudCompare's `//X Y Z ...`, or a
// `# x y z ...` comment whose first name is x. Columns named x, y, z (any case) are the position,
// else the first three columns are; every other column becomes a float32 field named by the header
// (quotes stripped, spaces turned into '_') or field_<column> without one. A PTS count line (a
// single integer before the data) is checked against the number of points. Coordinates are
// parsed as double and re-based on a round origin when larger than 1e4, so UTM-size values keep
// their precision. Empty lines and '#' comments are skipped.
//
// Writer: a header line `x y z name...` with the given separator, then shortest round-trip
// numbers (std::to_chars): world coordinates in double where the origin is not zero.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::io {
namespace {

constexpr double kRebaseAbove = 1e4;  // metres; float32 keeps ~1 mm up to about 1e4

Error fail(const std::string& name, std::string_view problem) {
    std::string message = name;
    message.append(": ").append(problem);
    return make_error(std::move(message));
}

Error fail_line(const std::string& name, std::size_t line, std::string_view problem) {
    std::string message = name;
    message.append(": line ").append(std::to_string(line)).append(": ").append(problem);
    return make_error(std::move(message));
}

bool is_blank(char c) {
    return c == ' ' || c == '\t';
}

std::string_view trim(std::string_view s) {
    while (!s.empty() && (is_blank(s.front()) || s.front() == '\r')) s.remove_prefix(1);
    while (!s.empty() && (is_blank(s.back()) || s.back() == '\r')) s.remove_suffix(1);
    return s;
}

// A token for an error message: short and printable.
std::string quoted(std::string_view token) {
    std::string out = "'";
    for (char c : token.substr(0, 24))
        out.push_back(
            static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e ? '?' : c);
    if (token.size() > 24) out.append("...");
    out.push_back('\'');
    return out;
}

enum class Separator { Blank, Comma, Semicolon };

Separator detect_separator(std::string_view line) {
    if (line.find(',') != std::string_view::npos) return Separator::Comma;
    if (line.find(';') != std::string_view::npos) return Separator::Semicolon;
    return Separator::Blank;
}

void split(std::string_view line, Separator sep, std::vector<std::string_view>& out) {
    out.clear();
    if (sep == Separator::Blank) {
        std::size_t i = 0;
        while (i < line.size()) {
            while (i < line.size() && is_blank(line[i])) ++i;
            const std::size_t start = i;
            while (i < line.size() && !is_blank(line[i])) ++i;
            if (i > start) out.push_back(line.substr(start, i - start));
        }
        return;
    }
    const char c = sep == Separator::Comma ? ',' : ';';
    std::size_t start = 0;
    for (;;) {
        const std::size_t end = line.find(c, start);
        out.push_back(trim(line.substr(start, end == std::string_view::npos ? end : end - start)));
        if (end == std::string_view::npos) break;
        start = end + 1;
    }
}

template <class T>
bool parse_number(std::string_view t, T& v) {
    if (!t.empty() && t.front() == '+') t.remove_prefix(1);  // from_chars rejects a leading '+'
    if (t.empty()) return false;
    auto r = std::from_chars(t.data(), t.data() + t.size(), v);
    if (r.ptr != t.data() + t.size()) return false;
    if (r.ec == std::errc::result_out_of_range) {
        // Overflow or underflow: take the double value, cast (inf, denormal or zero).
        double d = 0;
        auto rd = std::from_chars(t.data(), t.data() + t.size(), d);
        if (rd.ec == std::errc::result_out_of_range)
            d = std::strtod(std::string(t).c_str(), nullptr);
        v = static_cast<T>(d);
        return true;
    }
    return r.ec == std::errc();
}

bool numeric(std::string_view t) {
    double d;
    return parse_number(t, d);
}

std::string lower(std::string_view s) {
    std::string out(s);
    for (char& c : out)
        if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    return out;
}

std::string column_name(std::string_view token) {
    if (token.size() >= 2 && (token.front() == '"' || token.front() == '\'') &&
        token.back() == token.front())
        token = token.substr(1, token.size() - 2);
    std::string name(trim(token));
    for (char& c : name)
        if (is_blank(c) || c == ',' || c == ';') c = '_';
    return name;
}

// Names from a header line, or an empty vector when the line is not a header.
std::vector<std::string> header_names(std::string_view line) {
    bool comment = false;
    if (line.starts_with("//")) {
        line.remove_prefix(2);
    } else if (line.starts_with("#")) {
        line.remove_prefix(1);
        comment = true;
    }
    std::vector<std::string_view> tokens;
    split(trim(line), detect_separator(line), tokens);
    std::vector<std::string> names;
    for (auto t : tokens) names.push_back(column_name(t));
    if (names.empty()) return names;
    if (comment && lower(names[0]) != "x") return {};  // an ordinary comment
    const bool has_name = std::any_of(tokens.begin(), tokens.end(),
                                      [](std::string_view t) { return !t.empty() && !numeric(t); });
    if (!has_name) return {};
    return names;
}

struct Columns {
    std::size_t count = 0;
    std::size_t xyz[3] = {0, 1, 2};
    std::vector<std::size_t> field_columns;
    std::vector<std::string> field_names;
};

Columns columns_from(const std::vector<std::string>& names, std::size_t count, bool pts) {
    Columns c;
    c.count = count;
    if (!names.empty()) {
        std::size_t found[3] = {count, count, count};
        for (std::size_t k = 0; k < names.size(); ++k) {
            const std::string n = lower(names[k]);
            for (int a = 0; a < 3; ++a)
                if (n == std::string(1, static_cast<char>('x' + a)) && found[a] == count)
                    found[a] = k;
        }
        if (found[0] < count && found[1] < count && found[2] < count)
            std::copy(found, found + 3, c.xyz);
    }
    for (std::size_t k = 0; k < count; ++k) {
        if (k == c.xyz[0] || k == c.xyz[1] || k == c.xyz[2]) continue;
        std::string name = k < names.size() ? names[k] : "";
        if (names.empty() && pts) {  // Leica PTS: x y z intensity [r g b]
            static const char* pts4[] = {"intensity"};
            static const char* pts7[] = {"intensity", "red", "green", "blue"};
            static const char* pts6[] = {"red", "green", "blue"};
            if (count == 4) name = pts4[k - 3];
            if (count == 7) name = pts7[k - 3];
            if (count == 6) name = pts6[k - 3];
        }
        const bool taken =
            std::find(c.field_names.begin(), c.field_names.end(), name) != c.field_names.end();
        if (name.empty() || taken) name = "field_" + std::to_string(k);
        c.field_columns.push_back(k);
        c.field_names.push_back(std::move(name));
    }
    return c;
}

Eigen::Vector3d choose_origin(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    for (int a = 0; a < 3; ++a)
        if (lo[a] <= hi[a] && std::max(std::abs(lo[a]), std::abs(hi[a])) > kRebaseAbove)
            origin[a] = std::round(0.5 * (lo[a] + hi[a]));
    return origin;
}

bool has_extension(const std::string& name, std::string_view ext) {
    if (name.size() < ext.size()) return false;
    return lower(std::string_view(name).substr(name.size() - ext.size())) == ext;
}

// Parsed values before the origin is known.
struct Rows {
    std::vector<double> world;  // 3 per point
    std::vector<float> small;   // 3 per point: the float parse, for axes that stay un-rebased
    std::vector<float> values;  // field_columns.size() per point
};

}  // namespace

Expected<PointCloud> parse_text(std::string_view data, const std::string& name) {
    if (data.empty()) return fail(name, "empty file");
    if (std::memchr(data.data(), '\0', data.size()))
        return fail(name, "binary data in a text point cloud");

    Columns cols;
    bool have_columns = false, seen_content = false;
    std::vector<std::string> names;
    long long pts_count = -1;
    Separator sep = Separator::Blank;
    Rows rows;
    std::vector<std::string_view> tokens;
    const bool pts = has_extension(name, ".pts");
    // One point per line at most: reserving avoids re-copying the columns as they grow.
    const auto lines = static_cast<std::size_t>(std::count(data.begin(), data.end(), '\n')) + 1;
    rows.world.reserve(3 * lines);
    rows.small.reserve(3 * lines);

    std::size_t pos = 0, line_number = 0;
    while (pos < data.size()) {
        std::size_t end = data.find('\n', pos);
        if (end == std::string_view::npos) end = data.size();
        const std::string_view line = trim(data.substr(pos, end - pos));
        pos = end + 1;
        ++line_number;
        if (line.empty()) continue;

        if (!seen_content) {  // the first line with content may be a header or a PTS count
            seen_content = true;
            names = header_names(line);
            if (!names.empty()) {
                if (names.size() < 3)
                    return fail_line(name, line_number, "header names fewer than 3 columns");
                cols = columns_from(names, names.size(), pts);
                have_columns = true;
                continue;
            }
            if (line.front() == '#') {
                seen_content = false;
                continue;
            }
            long long count = 0;
            auto r = std::from_chars(line.data(), line.data() + line.size(), count);
            if (r.ec == std::errc() && r.ptr == line.data() + line.size() && count >= 0) {
                pts_count = count;
                continue;
            }
        }
        if (line.front() == '#') continue;
        if (rows.world.empty()) sep = detect_separator(line);
        split(line, sep, tokens);
        if (!have_columns) {
            if (tokens.size() < 3)
                return fail_line(
                    name, line_number,
                    "need at least 3 columns (x y z), found " + std::to_string(tokens.size()));
            cols = columns_from(names, tokens.size(), pts);
            have_columns = true;
        }
        if (tokens.size() != cols.count)
            return fail_line(name, line_number,
                             "expected " + std::to_string(cols.count) + " columns, found " +
                                 std::to_string(tokens.size()));
        for (int a = 0; a < 3; ++a) {
            const std::string_view t = tokens[cols.xyz[a]];
            double d = 0;
            if (!parse_number(t, d))
                return fail_line(name, line_number, quoted(t) + " is not a number");
            float f = static_cast<float>(d);
            // Exact float parse (no double rounding) for values that may stay un-rebased.
            if (std::abs(d) <= kRebaseAbove) parse_number(t, f);
            rows.world.push_back(d);
            rows.small.push_back(f);
        }
        if (rows.values.empty()) rows.values.reserve(cols.field_columns.size() * lines);
        for (std::size_t k : cols.field_columns) {
            float v = 0;
            if (!parse_number(tokens[k], v))
                return fail_line(name, line_number, quoted(tokens[k]) + " is not a number");
            rows.values.push_back(v);
        }
    }
    if (!seen_content) return fail(name, "no points and no header");
    const std::size_t n = rows.world.size() / 3;
    if (pts_count >= 0 && static_cast<std::size_t>(pts_count) != n)
        return fail(name, "count line says " + std::to_string(pts_count) + " points, found " +
                              std::to_string(n));

    PointCloud cloud;
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = 0; i < 3 * n; ++i)
        if (std::isfinite(rows.world[i])) {
            lo[i % 3] = std::min(lo[i % 3], rows.world[i]);
            hi[i % 3] = std::max(hi[i % 3], rows.world[i]);
        }
    cloud.origin = choose_origin(lo, hi);
    cloud.points.resize(n);
    for (std::size_t i = 0; i < n; ++i)
        for (int a = 0; a < 3; ++a)
            cloud.points[i][a] = cloud.origin[a] == 0.0
                                     ? rows.small[3 * i + a]
                                     : static_cast<float>(rows.world[3 * i + a] - cloud.origin[a]);
    const std::size_t nf = cols.field_columns.size();
    for (std::size_t k = 0; k < nf; ++k) {
        Field& f = cloud.fields.emplace_back(cols.field_names[k], ScalarType::Float32, n);
        auto dst = f.as<float>();
        for (std::size_t i = 0; i < n; ++i) dst[i] = rows.values[i * nf + k];
    }
    cloud.width = static_cast<std::uint32_t>(n);
    return cloud;
}

namespace {

template <class T>
void append_number(std::string& out, T v, int precision) {
    char buf[64];
    std::to_chars_result r;
    if constexpr (std::is_floating_point_v<T>) {
        if (precision > 0)
            r = std::to_chars(buf, buf + sizeof(buf), v, std::chars_format::general, precision);
        else
            r = std::to_chars(buf, buf + sizeof(buf), v);  // shortest exact
    } else {
        r = std::to_chars(buf, buf + sizeof(buf), v);
    }
    out.append(buf, static_cast<std::size_t>(r.ptr - buf));
}

void append_field(std::string& out, const Field& f, std::size_t i, int precision) {
    const std::byte* p = f.bytes.data() + i * scalar_size(f.type);
    auto put = [&](auto tag) {
        decltype(tag) v;
        std::memcpy(&v, p, sizeof(v));
        append_number(out, v, precision);
    };
    switch (f.type) {
        case ScalarType::Int8:
            put(std::int8_t{});
            break;
        case ScalarType::UInt8:
            put(std::uint8_t{});
            break;
        case ScalarType::Int16:
            put(std::int16_t{});
            break;
        case ScalarType::UInt16:
            put(std::uint16_t{});
            break;
        case ScalarType::Int32:
            put(std::int32_t{});
            break;
        case ScalarType::UInt32:
            put(std::uint32_t{});
            break;
        case ScalarType::Int64:
            put(std::int64_t{});
            break;
        case ScalarType::UInt64:
            put(std::uint64_t{});
            break;
        case ScalarType::Float32:
            put(float{});
            break;
        case ScalarType::Float64:
            put(double{});
            break;
    }
}

}  // namespace

Expected<std::string> encode_text(const PointCloud& cloud, char separator, int precision) {
    // Float32 needs 9 significant digits to round trip; at 9 or more use the shortest exact form.
    const int float_digits = precision >= 9 ? 0 : std::max(precision, 1);
    int world_digits[3] = {0, 0, 0};  // 0: shortest exact double
    for (int a = 0; a < 3; ++a)
        if (float_digits && cloud.origin[a] != 0.0)
            world_digits[a] = std::min(
                17, float_digits + static_cast<int>(std::log10(std::abs(cloud.origin[a])) + 1));

    std::string out = "x";
    out.push_back(separator);
    out.push_back('y');
    out.push_back(separator);
    out.push_back('z');
    for (const Field& f : cloud.fields) {
        out.push_back(separator);
        std::string name = f.name.empty() ? std::string("field") : f.name;
        for (char& c : name)
            if (c == separator || is_blank(c) || c == ',' || c == ';' || c == '\n' || c == '\r')
                c = '_';
        out.append(name);
    }
    out.push_back('\n');
    out.reserve(out.size() + cloud.size() * (40 + 12 * cloud.fields.size()));
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        for (int a = 0; a < 3; ++a) {
            if (a) out.push_back(separator);
            if (cloud.origin[a] == 0.0)
                append_number(out, cloud.points[i][a], float_digits);
            else
                append_number(out, cloud.origin[a] + static_cast<double>(cloud.points[i][a]),
                              world_digits[a]);
        }
        for (const Field& f : cloud.fields) {
            out.push_back(separator);
            append_field(out, f, i, float_digits);
        }
        out.push_back('\n');
    }
    return out;
}

// ---- KITTI Velodyne .bin: float32 x y z intensity per point, no header ----

Expected<PointCloud> parse_kitti_bin(std::string_view data, const std::string& name) {
    if (data.empty()) return fail(name, "empty file");
    if (data.size() % 16 != 0)
        return fail(name, "size " + std::to_string(data.size()) +
                              " bytes is not a multiple of 16 (float32 x y z intensity records)");
    const std::size_t n = data.size() / 16;
    PointCloud cloud;
    cloud.points.resize(n);
    Field& intensity = cloud.fields.emplace_back("intensity", ScalarType::Float32, n);
    auto dst = intensity.as<float>();
    for (std::size_t i = 0; i < n; ++i) {
        float r[4];
        std::memcpy(r, data.data() + 16 * i, 16);
        cloud.points[i] = Eigen::Vector3f(r[0], r[1], r[2]);
        dst[i] = r[3];
    }
    cloud.width = static_cast<std::uint32_t>(n);
    return cloud;
}

Expected<std::string> encode_kitti_bin(const PointCloud& cloud) {
    const Field* intensity = cloud.field("intensity");
    std::string out(cloud.size() * 16, '\0');
    for (std::size_t i = 0; i < cloud.size(); ++i) {
        const Eigen::Vector3d w = cloud.world(i);
        const float r[4] = {static_cast<float>(w.x()), static_cast<float>(w.y()),
                            static_cast<float>(w.z()),
                            intensity ? static_cast<float>(intensity->get(i)) : 0.0f};
        std::memcpy(out.data() + 16 * i, r, 16);
    }
    return out;
}

}  // namespace mapdiff::io
