// LAS 1.0 - 1.4 reader and writer, point data record formats 0 - 10, uncompressed.
// Section numbers refer to the ASPRS LAS Specification 1.4 R15 (2019).
//
// Fields: the standard attributes of the point format become fields with the names below (see
// `slots_for`); bytes beyond the standard record ("extra bytes") become fields named by the Extra
// Bytes VLR when there is one, else uint8 fields extra_0, extra_1, ... (by byte position).
// Extra bytes with a scale or offset are exposed raw; the scale and offset are kept in metadata.
//
// Metadata written by the reader and honoured by the writer:
//   las.version ("1.2"), las.point_format ("3"), las.scale_x/y/z, las.offset_x/y/z,
//   las.file_source_id, las.global_encoding, las.system_id, las.software, las.creation_day,
//   las.creation_year, las.guid (32 hex digits),
//   las.vlr.<k>.user / .id / .description / .data (hex): the VLRs other than Extra Bytes (e.g. the
//   coordinate system), copied back verbatim,
//   las.extra.<field>.scale / .offset: scale and offset of a scaled extra-bytes field.
// Without metadata the writer produces LAS 1.4 point format 6 (7 with red/green/blue), scale
// 0.001 and an offset from the cloud origin; fields the format cannot hold are written as extra
// bytes described by an Extra Bytes VLR, so any field survives a round trip.

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::io {
namespace {

static_assert(std::endian::native == std::endian::little,
              "the LAS reader copies little-endian records directly");

constexpr std::size_t kVlrHeaderSize = 54;   // section 2.5
constexpr std::size_t kEvlrHeaderSize = 60;  // section 2.6
constexpr std::size_t kExtraBytesEntry = 192;
constexpr std::uint16_t kStandardRecordLength[11] = {20, 28, 26, 34, 57, 63, 30, 36, 38, 59, 67};

Error fail(const std::string& name, std::string_view problem) {
    std::string message = name;
    message.append(": ").append(problem);
    return make_error(std::move(message));
}

template <class T>
T load(const char* p) {
    T v;
    std::memcpy(&v, p, sizeof(T));
    return v;
}

template <class T>
void store(std::string& out, std::size_t offset, T v) {
    std::memcpy(out.data() + offset, &v, sizeof(T));
}

std::string num(double v) {
    char buf[32];
    auto r = std::to_chars(buf, buf + sizeof(buf), v);
    return std::string(buf, r.ptr);
}

std::string num(std::uint64_t v) {
    return std::to_string(v);
}

// A fixed-size, NUL-padded string field.
std::string fixed_string(const char* p, std::size_t n) {
    std::size_t len = 0;
    while (len < n && p[len] != '\0') ++len;
    return std::string(p, len);
}

std::string to_hex(std::string_view bytes) {
    static constexpr char digits[] = "0123456789abcdef";
    std::string out;
    out.reserve(bytes.size() * 2);
    for (unsigned char c : bytes) {
        out.push_back(digits[c >> 4]);
        out.push_back(digits[c & 15]);
    }
    return out;
}

bool from_hex(std::string_view hex, std::string& out) {
    if (hex.size() % 2) return false;
    out.clear();
    for (std::size_t i = 0; i < hex.size(); i += 2) {
        unsigned v = 0;
        auto r = std::from_chars(hex.data() + i, hex.data() + i + 2, v, 16);
        if (r.ptr != hex.data() + i + 2) return false;
        out.push_back(static_cast<char>(v));
    }
    return true;
}

// One standard attribute of a point record: a whole little-endian value (bits == 0) or a bit
// field of one byte.
struct Slot {
    const char* name;
    ScalarType type;
    std::uint16_t offset;
    std::uint8_t shift = 0;
    std::uint8_t bits = 0;
};

void add_wave_packet(std::vector<Slot>& s, std::uint16_t at) {  // section 2.6 (formats 4,5,9,10)
    s.push_back({"wave_packet_index", ScalarType::UInt8, at});
    s.push_back({"wave_packet_offset", ScalarType::UInt64, static_cast<std::uint16_t>(at + 1)});
    s.push_back({"wave_packet_size", ScalarType::UInt32, static_cast<std::uint16_t>(at + 9)});
    s.push_back({"wave_return_point", ScalarType::Float32, static_cast<std::uint16_t>(at + 13)});
    s.push_back({"wave_xt", ScalarType::Float32, static_cast<std::uint16_t>(at + 17)});
    s.push_back({"wave_yt", ScalarType::Float32, static_cast<std::uint16_t>(at + 21)});
    s.push_back({"wave_zt", ScalarType::Float32, static_cast<std::uint16_t>(at + 25)});
}

void add_rgb(std::vector<Slot>& s, std::uint16_t at) {
    s.push_back({"red", ScalarType::UInt16, at});
    s.push_back({"green", ScalarType::UInt16, static_cast<std::uint16_t>(at + 2)});
    s.push_back({"blue", ScalarType::UInt16, static_cast<std::uint16_t>(at + 4)});
}

// The attributes after X, Y, Z (bytes 0-11) of each point data record format (section 2.7).
std::vector<Slot> slots_for(int format) {
    using T = ScalarType;
    std::vector<Slot> s;
    s.push_back({"intensity", T::UInt16, 12});
    if (format <= 5) {  // formats 0-5: 3-bit returns, 5-bit class, int8 scan angle rank
        s.push_back({"return_number", T::UInt8, 14, 0, 3});
        s.push_back({"number_of_returns", T::UInt8, 14, 3, 3});
        s.push_back({"scan_direction_flag", T::UInt8, 14, 6, 1});
        s.push_back({"edge_of_flight_line", T::UInt8, 14, 7, 1});
        s.push_back({"classification", T::UInt8, 15, 0, 5});
        s.push_back({"synthetic", T::UInt8, 15, 5, 1});
        s.push_back({"key_point", T::UInt8, 15, 6, 1});
        s.push_back({"withheld", T::UInt8, 15, 7, 1});
        s.push_back({"scan_angle", T::Int8, 16});
        s.push_back({"user_data", T::UInt8, 17});
        s.push_back({"point_source_id", T::UInt16, 18});
        if (format != 0 && format != 2) s.push_back({"gps_time", T::Float64, 20});
        if (format == 2) add_rgb(s, 20);
        if (format == 3 || format == 5) add_rgb(s, 28);
        if (format == 4) add_wave_packet(s, 28);
        if (format == 5) add_wave_packet(s, 34);
        return s;
    }
    // formats 6-10: 4-bit returns, flags byte, 8-bit class, int16 scan angle (0.006 degree units)
    s.push_back({"return_number", T::UInt8, 14, 0, 4});
    s.push_back({"number_of_returns", T::UInt8, 14, 4, 4});
    s.push_back({"synthetic", T::UInt8, 15, 0, 1});
    s.push_back({"key_point", T::UInt8, 15, 1, 1});
    s.push_back({"withheld", T::UInt8, 15, 2, 1});
    s.push_back({"overlap", T::UInt8, 15, 3, 1});
    s.push_back({"scanner_channel", T::UInt8, 15, 4, 2});
    s.push_back({"scan_direction_flag", T::UInt8, 15, 6, 1});
    s.push_back({"edge_of_flight_line", T::UInt8, 15, 7, 1});
    s.push_back({"classification", T::UInt8, 16});
    s.push_back({"user_data", T::UInt8, 17});
    s.push_back({"scan_angle", T::Int16, 18});
    s.push_back({"point_source_id", T::UInt16, 20});
    s.push_back({"gps_time", T::Float64, 22});
    if (format == 7 || format == 8 || format == 10) add_rgb(s, 30);
    if (format == 8 || format == 10) s.push_back({"nir", T::UInt16, 36});
    if (format == 9) add_wave_packet(s, 30);
    if (format == 10) add_wave_packet(s, 38);
    return s;
}

// Extra Bytes data types 1-10 (section 2.5.4, table 24); 0 means "undocumented bytes".
bool extra_type(int data_type, ScalarType& type) {
    static constexpr ScalarType types[] = {
        ScalarType::UInt8,   ScalarType::Int8,   ScalarType::UInt16, ScalarType::Int16,
        ScalarType::UInt32,  ScalarType::Int32,  ScalarType::UInt64, ScalarType::Int64,
        ScalarType::Float32, ScalarType::Float64};
    if (data_type < 1 || data_type > 10) return false;
    type = types[data_type - 1];
    return true;
}

int extra_code(ScalarType type) {
    switch (type) {
        case ScalarType::UInt8:
            return 1;
        case ScalarType::Int8:
            return 2;
        case ScalarType::UInt16:
            return 3;
        case ScalarType::Int16:
            return 4;
        case ScalarType::UInt32:
            return 5;
        case ScalarType::Int32:
            return 6;
        case ScalarType::UInt64:
            return 7;
        case ScalarType::Int64:
            return 8;
        case ScalarType::Float32:
            return 9;
        case ScalarType::Float64:
            return 10;
    }
    return 0;
}

// One field carved out of the extra bytes of each record.
struct ExtraField {
    std::string name;
    ScalarType type;
    std::size_t offset;  // within the record
    double scale = 0.0, add = 0.0;
    bool scaled = false, offset_set = false;
};

// Turns Extra Bytes VLR entries into fields over the `extra` bytes that follow the standard
// record at `start`; bytes no entry describes become uint8 extra_<k>.
std::vector<ExtraField> extra_fields(std::string_view descriptors,
                                     std::size_t start,
                                     std::size_t extra) {
    std::vector<ExtraField> out;
    std::size_t used = 0;
    for (std::size_t e = 0; e + kExtraBytesEntry <= descriptors.size(); e += kExtraBytesEntry) {
        const char* d = descriptors.data() + e;
        const int data_type = static_cast<unsigned char>(d[2]);
        const int options = static_cast<unsigned char>(d[3]);
        std::string base = fixed_string(d + 4, 32);
        if (base.empty()) base = "extra_" + std::to_string(used);
        ScalarType type = ScalarType::UInt8;
        std::size_t elements = 1;
        if (data_type == 0) {
            elements = static_cast<std::size_t>(options);  // undocumented: options = byte count
        } else if (extra_type(data_type, type)) {
        } else if (extra_type(data_type - 10, type) && data_type <= 20) {
            elements = 2;  // deprecated array types 11-30
        } else if (extra_type(data_type - 20, type) && data_type <= 30) {
            elements = 3;
        } else {
            break;  // unknown type: the rest is exposed as raw bytes
        }
        const std::size_t width = scalar_size(type);
        if (used + elements * width > extra) break;
        for (std::size_t k = 0; k < elements; ++k) {
            ExtraField f;
            f.name = elements == 1 ? base : base + "_" + std::to_string(k);
            f.type = type;
            f.offset = start + used;
            if (data_type != 0) {
                f.scaled = options & 8;
                f.offset_set = options & 16;
                f.scale = load<double>(d + 112 + 8 * k);
                f.add = load<double>(d + 136 + 8 * k);
            }
            out.push_back(std::move(f));
            used += width;
        }
    }
    for (std::size_t k = used; k < extra; ++k)
        out.push_back({"extra_" + std::to_string(k), ScalarType::UInt8, start + k});
    return out;
}

Eigen::Vector3d choose_origin(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    // A round value near the data: float32 offsets from it keep sub-millimetre precision over a
    // few kilometres, while small coordinates stay as they are.
    Eigen::Vector3d origin = Eigen::Vector3d::Zero();
    for (int a = 0; a < 3; ++a)
        if (std::max(std::abs(lo[a]), std::abs(hi[a])) > 1e4)
            origin[a] = std::round(0.5 * (lo[a] + hi[a]));
    return origin;
}

// ---- reader ----------------------------------------------------------------------------------

struct Header {
    int major = 0, minor = 0;
    std::size_t header_size = 0, point_offset = 0;
    std::uint32_t vlr_count = 0;
    int format = 0;
    std::size_t record_length = 0;
    std::uint64_t count = 0;
    double scale[3] = {}, offset[3] = {};
    std::uint64_t evlr_start = 0;
    std::uint32_t evlr_count = 0;
};

// Public header block, section 2.4. Returns an empty string or the problem.
std::string read_header(std::string_view data, Header& h) {
    if (data.empty()) return "empty file";
    if (data.size() < 4 || data.substr(0, 4) != "LASF") return "not a LAS file (no LASF signature)";
    if (data.size() < 227) return "truncated LAS header";
    const char* p = data.data();
    h.major = static_cast<unsigned char>(p[24]);
    h.minor = static_cast<unsigned char>(p[25]);
    if (h.major != 1 || h.minor > 4)
        return "unsupported LAS version " + std::to_string(h.major) + "." + std::to_string(h.minor);
    h.header_size = load<std::uint16_t>(p + 94);
    h.point_offset = load<std::uint32_t>(p + 96);
    h.vlr_count = load<std::uint32_t>(p + 100);
    const std::size_t needed = h.minor >= 4 ? 375 : h.minor == 3 ? 235 : 227;
    if (h.header_size < needed)
        return "header size " + std::to_string(h.header_size) + " is too small for LAS 1." +
               std::to_string(h.minor);
    if (h.header_size > data.size()) return "truncated LAS header";
    const int format_byte = static_cast<unsigned char>(p[104]);
    if (format_byte & 0xC0) return "LAZ compressed data is not supported";
    h.format = format_byte & 0x3F;
    if (h.format > 10) return "unknown point data record format " + std::to_string(h.format);
    h.record_length = load<std::uint16_t>(p + 105);
    if (h.record_length < kStandardRecordLength[h.format])
        return "point record length " + std::to_string(h.record_length) + " is shorter than the " +
               std::to_string(kStandardRecordLength[h.format]) + " bytes of point format " +
               std::to_string(h.format);
    h.count = load<std::uint32_t>(p + 107);
    for (int a = 0; a < 3; ++a) {
        h.scale[a] = load<double>(p + 131 + 8 * a);
        h.offset[a] = load<double>(p + 155 + 8 * a);
        if (!std::isfinite(h.scale[a]) || !std::isfinite(h.offset[a]) || h.scale[a] == 0.0)
            return "invalid scale or offset in the header";
    }
    if (h.minor >= 4) {
        h.evlr_start = load<std::uint64_t>(p + 235);
        h.evlr_count = load<std::uint32_t>(p + 243);
        if (const auto count64 = load<std::uint64_t>(p + 247); count64 != 0) h.count = count64;
    }
    if (h.point_offset < h.header_size || h.point_offset > data.size())
        return "offset to point data " + std::to_string(h.point_offset) + " is outside the file";
    const std::size_t available = (data.size() - h.point_offset) / h.record_length;
    if (h.count > available)
        return "header says " + std::to_string(h.count) + " points but the file holds only " +
               std::to_string(available) + " (truncated?)";
    return {};
}

struct Vlr {
    std::string user, description;
    std::uint16_t id;
    std::string_view payload;
};

// The VLRs after the header and, for 1.4, the EVLRs after the points (sections 2.5, 2.6).
std::string read_vlrs(std::string_view data, const Header& h, std::vector<Vlr>& vlrs) {
    std::size_t at = h.header_size;
    for (std::uint32_t k = 0; k < h.vlr_count; ++k) {
        if (data.size() - at < kVlrHeaderSize) return "truncated VLR " + std::to_string(k);
        const char* p = data.data() + at;
        const std::size_t length = load<std::uint16_t>(p + 20);
        if (data.size() - at - kVlrHeaderSize < length) return "truncated VLR " + std::to_string(k);
        vlrs.push_back({fixed_string(p + 2, 16), fixed_string(p + 22, 32),
                        load<std::uint16_t>(p + 18), data.substr(at + kVlrHeaderSize, length)});
        at += kVlrHeaderSize + length;
    }
    if (h.evlr_count == 0) return {};
    if (h.evlr_start > data.size()) return "EVLR start is outside the file";
    at = static_cast<std::size_t>(h.evlr_start);
    for (std::uint32_t k = 0; k < h.evlr_count; ++k) {
        if (data.size() - at < kEvlrHeaderSize) return "truncated EVLR " + std::to_string(k);
        const char* p = data.data() + at;
        const std::uint64_t length = load<std::uint64_t>(p + 20);
        if (data.size() - at - kEvlrHeaderSize < length)
            return "truncated EVLR " + std::to_string(k);
        // Only Extra Bytes descriptors matter for reading; waveform data can be huge, skip it.
        if (load<std::uint16_t>(p + 18) == 4)
            vlrs.push_back({fixed_string(p + 2, 16), fixed_string(p + 28, 32), 4,
                            data.substr(at + kEvlrHeaderSize, length)});
        at += kEvlrHeaderSize + static_cast<std::size_t>(length);
    }
    return {};
}

void keep_header_metadata(std::string_view data, const Header& h, PointCloud& cloud) {
    const char* p = data.data();
    cloud.set_meta("las.version", std::to_string(h.major) + "." + std::to_string(h.minor));
    cloud.set_meta("las.point_format", std::to_string(h.format));
    static const char* axes[] = {"x", "y", "z"};
    for (int a = 0; a < 3; ++a) {
        cloud.set_meta(std::string("las.scale_") + axes[a], num(h.scale[a]));
        cloud.set_meta(std::string("las.offset_") + axes[a], num(h.offset[a]));
    }
    cloud.set_meta("las.file_source_id", num(std::uint64_t{load<std::uint16_t>(p + 4)}));
    cloud.set_meta("las.global_encoding", num(std::uint64_t{load<std::uint16_t>(p + 6)}));
    cloud.set_meta("las.guid", to_hex(data.substr(8, 16)));
    cloud.set_meta("las.system_id", fixed_string(p + 26, 32));
    cloud.set_meta("las.software", fixed_string(p + 58, 32));
    cloud.set_meta("las.creation_day", num(std::uint64_t{load<std::uint16_t>(p + 90)}));
    cloud.set_meta("las.creation_year", num(std::uint64_t{load<std::uint16_t>(p + 92)}));
}

// Returns an empty string or the problem.
std::string read_points(std::string_view data,
                        const Header& h,
                        const std::vector<ExtraField>& extras,
                        PointCloud& cloud) {
    const std::size_t n = static_cast<std::size_t>(h.count);
    const char* base = data.data() + h.point_offset;
    const std::size_t rl = h.record_length;

    // Pass 1: bounds in world coordinates (X * scale + offset in double), to choose the origin.
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = 0; i < n; ++i) {
        const char* r = base + i * rl;
        for (int a = 0; a < 3; ++a) {
            const double w = load<std::int32_t>(r + 4 * a) * h.scale[a] + h.offset[a];
            lo[a] = std::min(lo[a], w);
            hi[a] = std::max(hi[a], w);
        }
    }
    if (n && !(lo.allFinite() && hi.allFinite()))
        return "coordinates overflow (scale or offset too large)";
    cloud.origin = n ? choose_origin(lo, hi) : Eigen::Vector3d::Zero();

    // Pass 2: positions relative to the origin, and every attribute.
    struct Column {
        std::string name;
        ScalarType type;
        std::size_t offset;
        int shift = 0, mask = 0;  // mask 0: copy the whole value
        std::byte* dst = nullptr;
        std::size_t width = 0;
    };
    std::vector<Column> columns;
    for (const Slot& s : slots_for(h.format))
        columns.push_back({s.name, s.type, s.offset, s.shift, s.bits ? (1 << s.bits) - 1 : 0});
    // Up to 65535 extra fields: look names up in a hash map, not by scanning.
    std::unordered_map<std::string, std::size_t> index;
    for (std::size_t c = 0; c < columns.size(); ++c) index.emplace(columns[c].name, c);
    const std::size_t standard_count = columns.size();
    for (const ExtraField& e : extras) {
        std::string name = e.name;
        if (auto same = index.find(name); same != index.end()) {
            if (same->second < standard_count) {
                // An extra-bytes field named like a standard one holds what the standard slot
                // could not (our writer puts it there): it replaces the standard field.
                columns[same->second].name.clear();
                index.erase(same);
            } else {
                name.append("_").append(std::to_string(e.offset));
                while (index.count(name)) name.append("_");
            }
        }
        if (e.scaled) cloud.metadata.emplace_back("las.extra." + name + ".scale", num(e.scale));
        if (e.offset_set) cloud.metadata.emplace_back("las.extra." + name + ".offset", num(e.add));
        index.emplace(name, columns.size());
        columns.push_back({std::move(name), e.type, e.offset});
    }
    std::erase_if(columns, [](const Column& c) { return c.name.empty(); });
    cloud.fields.reserve(columns.size());
    for (Column& c : columns) {
        c.dst = cloud.fields.emplace_back(c.name, c.type, n).bytes.data();
        c.width = scalar_size(c.type);
    }

    cloud.points.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        const char* r = base + i * rl;
        for (int a = 0; a < 3; ++a) {
            const double w = load<std::int32_t>(r + 4 * a) * h.scale[a] + h.offset[a];
            cloud.points[i][a] = static_cast<float>(w - cloud.origin[a]);
        }
        for (const Column& c : columns) {
            if (c.mask) {
                const auto byte = static_cast<unsigned char>(r[c.offset]);
                c.dst[i] = static_cast<std::byte>((byte >> c.shift) & c.mask);
            } else {
                std::memcpy(c.dst + i * c.width, r + c.offset, c.width);
            }
        }
    }
    cloud.width = static_cast<std::uint32_t>(n);
    cloud.height = 1;
    return {};
}

}  // namespace

Expected<PointCloud> parse_las(std::string_view data, const std::string& name) {
    Header h;
    if (std::string problem = read_header(data, h); !problem.empty()) return fail(name, problem);
    std::vector<Vlr> vlrs;
    if (std::string problem = read_vlrs(data, h, vlrs); !problem.empty())
        return fail(name, problem);

    PointCloud cloud;
    keep_header_metadata(data, h, cloud);
    std::string descriptors;
    int kept = 0;
    for (const Vlr& v : vlrs) {
        if (v.user == "laszip encoded" || v.id == 22204)
            return fail(name, "LAZ compressed data is not supported");
        if (v.user == "LASF_Spec" && v.id == 4) {
            descriptors.append(v.payload);
            continue;
        }
        const std::string key = "las.vlr." + std::to_string(kept++);
        cloud.set_meta(key + ".user", v.user);
        cloud.set_meta(key + ".id", std::to_string(v.id));
        cloud.set_meta(key + ".description", v.description);
        cloud.set_meta(key + ".data", to_hex(v.payload));
    }
    const std::size_t standard = kStandardRecordLength[h.format];
    const auto extras = extra_fields(descriptors, standard, h.record_length - standard);
    if (std::string problem = read_points(data, h, extras, cloud); !problem.empty())
        return fail(name, problem);
    return cloud;
}

// ---- writer ----------------------------------------------------------------------------------

namespace {

struct Layout {
    int minor = 4;
    int format = 6;
    double scale[3] = {0.001, 0.001, 0.001};
    double offset[3] = {0, 0, 0};
    bool offset_given = false;
};

bool meta_number(const PointCloud& cloud, const std::string& key, double& out) {
    const std::string* v = cloud.meta(key);
    if (!v) return false;
    double x = 0;
    auto r = std::from_chars(v->data(), v->data() + v->size(), x);
    if (r.ec != std::errc() || r.ptr != v->data() + v->size() || !std::isfinite(x)) return false;
    out = x;
    return true;
}

// Version, format, scale and offset: from the metadata a LAS reader left, else the defaults.
Layout choose_layout(const PointCloud& cloud) {
    Layout l;
    double format = 0, version = 0;
    if (meta_number(cloud, "las.point_format", format) && format >= 0 && format <= 10 &&
        format == std::floor(format)) {
        l.format = static_cast<int>(format);
        l.minor = 4;
        if (meta_number(cloud, "las.version", version) && version >= 1.0 && version <= 1.45)
            l.minor = static_cast<int>(std::lround((version - 1.0) * 10));
        if (l.format > 5) l.minor = 4;  // formats 6-10 exist only in 1.4
    } else {
        l.format = cloud.field("red") && cloud.field("green") && cloud.field("blue") ? 7 : 6;
    }
    static const char* axes[] = {"x", "y", "z"};
    bool all_offsets = true;
    for (int a = 0; a < 3; ++a) {
        double s = 0, o = 0;
        if (meta_number(cloud, std::string("las.scale_") + axes[a], s) && s != 0) l.scale[a] = s;
        if (meta_number(cloud, std::string("las.offset_") + axes[a], o))
            l.offset[a] = o;
        else
            all_offsets = false;
    }
    l.offset_given = all_offsets;
    if (!all_offsets)
        for (int a = 0; a < 3; ++a) l.offset[a] = std::round(cloud.origin[a]);
    return l;
}

template <class T>
bool fits(double v) {
    if (std::isnan(v)) return std::is_floating_point_v<T>;
    if constexpr (std::is_floating_point_v<T>) {
        return static_cast<double>(static_cast<T>(v)) == v || std::isinf(v);
    } else {
        if (v < static_cast<double>(std::numeric_limits<T>::min()) ||
            v > static_cast<double>(std::numeric_limits<T>::max()))
            return false;
        return static_cast<double>(static_cast<T>(v)) == v;
    }
}

bool fits_type(double v, ScalarType t) {
    switch (t) {
        case ScalarType::Int8:
            return fits<std::int8_t>(v);
        case ScalarType::UInt8:
            return fits<std::uint8_t>(v);
        case ScalarType::Int16:
            return fits<std::int16_t>(v);
        case ScalarType::UInt16:
            return fits<std::uint16_t>(v);
        case ScalarType::Int32:
            return fits<std::int32_t>(v);
        case ScalarType::UInt32:
            return fits<std::uint32_t>(v);
        case ScalarType::Int64:
            return fits<std::int64_t>(v);
        case ScalarType::UInt64:
            return fits<std::uint64_t>(v);
        case ScalarType::Float32:
            return fits<float>(v);
        case ScalarType::Float64:
            return true;
    }
    return false;
}

// Whether every value of `f` can go into `slot` and read back equal.
bool slot_accepts(const Slot& slot, const Field& f) {
    if (!slot.bits && f.type == slot.type) return true;
    const bool wide_int = f.type == ScalarType::Int64 || f.type == ScalarType::UInt64;
    if (wide_int && slot.type != f.type) return false;  // get() is not exact past 2^53
    for (std::size_t i = 0; i < f.size(); ++i) {
        const double v = f.get(i);
        if (!fits_type(v, slot.type)) return false;
        if (slot.bits && v >= static_cast<double>(1 << slot.bits)) return false;
    }
    return true;
}

void put_string(std::string& out, std::size_t at, std::string_view s, std::size_t n) {
    std::memcpy(out.data() + at, s.data(), std::min(s.size(), n));
}

struct OutVlr {
    std::string user, description;
    std::uint16_t id;
    std::string payload;
};

std::vector<OutVlr> kept_vlrs(const PointCloud& cloud) {
    std::vector<OutVlr> out;
    for (int k = 0;; ++k) {
        const std::string key = "las.vlr." + std::to_string(k);
        const std::string *user = cloud.meta(key + ".user"), *id = cloud.meta(key + ".id"),
                          *data = cloud.meta(key + ".data"),
                          *desc = cloud.meta(key + ".description");
        if (!user || !id || !data) break;
        OutVlr v;
        v.user = *user;
        v.description = desc ? *desc : "";
        unsigned id_value = 0;
        std::from_chars(id->data(), id->data() + id->size(), id_value);
        v.id = static_cast<std::uint16_t>(id_value);
        if (!from_hex(*data, v.payload) || v.payload.size() > 65535) continue;
        out.push_back(std::move(v));
    }
    return out;
}

std::string extra_bytes_vlr(const PointCloud& cloud, const std::vector<const Field*>& extras) {
    std::string payload(extras.size() * kExtraBytesEntry, '\0');
    for (std::size_t k = 0; k < extras.size(); ++k) {
        const std::size_t at = k * kExtraBytesEntry;
        const Field& f = *extras[k];
        int options = 0;
        double s = 0, o = 0;
        if (meta_number(cloud, "las.extra." + f.name + ".scale", s)) {
            options |= 8;
            store(payload, at + 112, s);
        }
        if (meta_number(cloud, "las.extra." + f.name + ".offset", o)) {
            options |= 16;
            store(payload, at + 136, o);
        }
        payload[at + 2] = static_cast<char>(extra_code(f.type));
        payload[at + 3] = static_cast<char>(options);
        put_string(payload, at + 4, f.name, 32);  // longer names are cut to the 32 LAS allows
    }
    return payload;
}

}  // namespace

Expected<std::string> encode_las(const PointCloud& cloud) {
    const Layout l = choose_layout(cloud);
    const std::size_t n = cloud.size();
    if (l.minor < 4 && n > std::numeric_limits<std::uint32_t>::max())
        return make_error("more than 2^32 points need LAS 1.4");

    // Integer coordinates (section 2.4: X = (x - offset) / scale), checked against int32.
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (std::size_t i = 0; i < n; ++i) {
        if (!is_finite(cloud.points[i]))
            return make_error("point " + std::to_string(i) + " is not finite; LAS cannot store it");
        const Eigen::Vector3d w = cloud.world(i);
        lo = lo.cwiseMin(w);
        hi = hi.cwiseMax(w);
    }
    Layout layout = l;
    auto in_range = [&](int a) {
        const double q1 = (lo[a] - layout.offset[a]) / layout.scale[a];
        const double q2 = (hi[a] - layout.offset[a]) / layout.scale[a];
        const double limit = 2147483646.0;
        return std::abs(q1) <= limit && std::abs(q2) <= limit;
    };
    for (int a = 0; a < 3 && n; ++a) {
        if (in_range(a)) continue;
        if (!l.offset_given) layout.offset[a] = std::round(0.5 * (lo[a] + hi[a]));
        if (!in_range(a))
            return make_error("coordinates span too much for LAS int32 at scale " +
                              num(layout.scale[a]));
    }

    // Standard attributes the cloud can fill exactly; everything else goes to extra bytes.
    const std::vector<Slot> slots = slots_for(layout.format);
    std::vector<const Field*> slot_source(slots.size(), nullptr);
    std::vector<bool> used(cloud.fields.size(), false);
    for (std::size_t s = 0; s < slots.size(); ++s) {
        const Field* f = cloud.field(slots[s].name);
        if (f && slot_accepts(slots[s], *f)) {
            slot_source[s] = f;
            used[static_cast<std::size_t>(f - cloud.fields.data())] = true;
        }
    }
    std::vector<const Field*> extras;
    std::size_t extra_size = 0;
    for (std::size_t k = 0; k < cloud.fields.size(); ++k)
        if (!used[k]) {
            extras.push_back(&cloud.fields[k]);
            extra_size += scalar_size(cloud.fields[k].type);
        }
    if (extras.size() * kExtraBytesEntry > 65535)  // the VLR length is a uint16
        return make_error("too many fields for LAS: at most 341 beyond the standard ones, got " +
                          std::to_string(extras.size()));
    const std::size_t standard = kStandardRecordLength[layout.format];
    const std::size_t rl = standard + extra_size;
    if (rl > 65535) return make_error("too many fields for one LAS point record (65535 bytes)");

    std::vector<OutVlr> vlrs = kept_vlrs(cloud);
    if (!extras.empty())
        vlrs.push_back({"LASF_Spec", "Extra Bytes", 4, extra_bytes_vlr(cloud, extras)});
    const std::size_t header_size = layout.minor >= 4 ? 375 : layout.minor == 3 ? 235 : 227;
    std::size_t point_offset = header_size;
    for (const OutVlr& v : vlrs) point_offset += kVlrHeaderSize + v.payload.size();
    if (point_offset > std::numeric_limits<std::uint32_t>::max())
        return make_error("VLRs too large for a LAS header");

    std::string out(point_offset + n * rl, '\0');
    // Points first, so that the header can carry the bounds and return counts.
    std::array<std::uint64_t, 15> by_return{};
    Eigen::Vector3d wlo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d whi = -wlo;
    const int max_return = layout.format <= 5 ? 5 : 15;
    for (std::size_t i = 0; i < n; ++i) {
        char* r = out.data() + point_offset + i * rl;
        const Eigen::Vector3d w = cloud.world(i);
        for (int a = 0; a < 3; ++a) {
            const auto q = static_cast<std::int32_t>(
                std::llround((w[a] - layout.offset[a]) / layout.scale[a]));
            std::memcpy(r + 4 * a, &q, 4);
            const double back = q * layout.scale[a] + layout.offset[a];
            wlo[a] = std::min(wlo[a], back);
            whi[a] = std::max(whi[a], back);
        }
        for (std::size_t s = 0; s < slots.size(); ++s) {
            const Field* f = slot_source[s];
            if (!f) continue;
            const Slot& slot = slots[s];
            if (slot.bits) {
                const auto v = static_cast<unsigned>(f->get(i));
                r[slot.offset] = static_cast<char>(static_cast<unsigned char>(r[slot.offset]) |
                                                   (v << slot.shift));
                if (std::string_view(slot.name) == "return_number" && v >= 1 &&
                    static_cast<int>(v) <= max_return)
                    ++by_return[v - 1];
            } else if (f->type == slot.type) {
                const std::size_t w8 = scalar_size(slot.type);
                std::memcpy(r + slot.offset, f->bytes.data() + i * w8, w8);
            } else {
                Field one(slot.name, slot.type, 1);
                one.set(0, f->get(i));
                std::memcpy(r + slot.offset, one.bytes.data(), one.bytes.size());
            }
        }
        std::size_t at = standard;
        for (const Field* f : extras) {
            const std::size_t w8 = scalar_size(f->type);
            std::memcpy(r + at, f->bytes.data() + i * w8, w8);
            at += w8;
        }
    }

    // Public header block, section 2.4.
    auto meta_int = [&](const char* key, double fallback) {
        double v = fallback;
        meta_number(cloud, key, v);
        return v;
    };
    std::memcpy(out.data(), "LASF", 4);
    store(out, 4, static_cast<std::uint16_t>(meta_int("las.file_source_id", 0)));
    const double default_encoding = layout.format >= 6 ? 16 : 0;  // bit 4: WKT, needed for 6-10
    store(out, 6, static_cast<std::uint16_t>(meta_int("las.global_encoding", default_encoding)));
    if (const std::string* guid = cloud.meta("las.guid")) {
        std::string bytes;
        if (from_hex(*guid, bytes) && bytes.size() == 16) put_string(out, 8, bytes, 16);
    }
    out[24] = 1;
    out[25] = static_cast<char>(layout.minor);
    const std::string* system = cloud.meta("las.system_id");
    const std::string* software = cloud.meta("las.software");
    put_string(out, 26, system ? *system : "mapdiff", 32);
    put_string(out, 58, software ? *software : "mapdiff", 32);
    store(out, 90, static_cast<std::uint16_t>(meta_int("las.creation_day", 0)));
    store(out, 92, static_cast<std::uint16_t>(meta_int("las.creation_year", 0)));
    store(out, 94, static_cast<std::uint16_t>(header_size));
    store(out, 96, static_cast<std::uint32_t>(point_offset));
    store(out, 100, static_cast<std::uint32_t>(vlrs.size()));
    out[104] = static_cast<char>(layout.format);
    store(out, 105, static_cast<std::uint16_t>(rl));
    // Legacy counts: zero for formats 6-10 and when they do not fit (section 2.4, 1.4 notes).
    const bool legacy = layout.format <= 5 && n <= std::numeric_limits<std::uint32_t>::max();
    store(out, 107, static_cast<std::uint32_t>(legacy ? n : 0));
    for (int k = 0; k < 5; ++k)
        store(out, 111 + 4 * k, static_cast<std::uint32_t>(legacy ? by_return[k] : 0));
    for (int a = 0; a < 3; ++a) {
        store(out, 131 + 8 * a, layout.scale[a]);
        store(out, 155 + 8 * a, layout.offset[a]);
        store(out, 179 + 16 * a, n ? whi[a] : 0.0);
        store(out, 187 + 16 * a, n ? wlo[a] : 0.0);
    }
    if (layout.minor >= 4) {
        store(out, 247, static_cast<std::uint64_t>(n));
        for (int k = 0; k < 15; ++k) store(out, 255 + 8 * k, by_return[k]);
    }

    std::size_t at = header_size;  // VLRs, section 2.5
    for (const OutVlr& v : vlrs) {
        put_string(out, at + 2, v.user, 16);
        store(out, at + 18, v.id);
        store(out, at + 20, static_cast<std::uint16_t>(v.payload.size()));
        put_string(out, at + 22, v.description, 32);
        put_string(out, at + kVlrHeaderSize, v.payload, v.payload.size());
        at += kVlrHeaderSize + v.payload.size();
    }
    return out;
}

}  // namespace mapdiff::io
