// PCD (PCL's point cloud format), versions 0.5 to 0.7, DATA ascii | binary | binary_compressed.
//
// Reading: every header field becomes a column of the type it was stored in; COUNT k fields
// become name_0..name_{k-1}; padding fields named "_" are skipped; x y z become the points
// (float64 coordinates: see the origin convention in scalar_columns.hpp). Writing: x y z, then
// each field with COUNT 1, except that runs name_0..name_{k-1} of one type are written back as
// one field with COUNT k, so descriptors such as fpfh keep the layout PCL expects.
// Binary data is little endian, as PCL writes it on every machine it runs on.

#include <lzf.h>

#include <bit>
#include <cstring>
#include <limits>
#include <unordered_set>

#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/scalar_columns.hpp"

namespace mapdiff::io {

static_assert(std::endian::native == std::endian::little, "PCD binary is read as little endian");

using namespace detail;

namespace {

// Bounds that keep hostile headers from allocating without data behind them.
constexpr std::uint64_t kMaxColumns = 1u << 16;
// LZF emits at most 264 bytes for every 3 input bytes (its longest back reference).
constexpr std::uint64_t kLzfMaxRatio = 88;

// One field of the header, with its place in a point record of the binary layout.
struct PcdField {
    std::string name;
    char type = 'F';         // I, U or F
    std::uint64_t size = 4;  // bytes per element
    std::uint64_t count = 1;
    std::uint64_t offset = 0;  // bytes from the start of a point record
};

struct PcdHeader {
    std::vector<PcdField> fields;
    std::uint64_t width = 0, height = 1, points = 0;
    Viewpoint viewpoint{0, 0, 0, 1, 0, 0, 0};
    std::string data;                       // ascii, binary or binary_compressed
    std::size_t data_begin = 0;             // first byte after the DATA line
    std::uint64_t stride = 0;               // bytes per point record
    std::optional<Eigen::Vector3d> origin;  // from a "# mapdiff origin" comment
};

// One scalar column of the file: element `element` of field `field`.
struct PcdColumn {
    std::string name;
    ScalarType type;
    std::size_t size;
    std::uint64_t offset;  // within a point record
    std::size_t field;
    std::uint64_t element;
    bool padding;
};

std::optional<ScalarType> scalar_type(char type, std::uint64_t size) {
    switch (type) {
        case 'I':
            if (size == 1) return ScalarType::Int8;
            if (size == 2) return ScalarType::Int16;
            if (size == 4) return ScalarType::Int32;
            if (size == 8) return ScalarType::Int64;
            break;
        case 'U':
            if (size == 1) return ScalarType::UInt8;
            if (size == 2) return ScalarType::UInt16;
            if (size == 4) return ScalarType::UInt32;
            if (size == 8) return ScalarType::UInt64;
            break;
        case 'F':
            if (size == 4) return ScalarType::Float32;
            if (size == 8) return ScalarType::Float64;
            break;
        default:
            break;
    }
    return std::nullopt;
}

char pcd_type_letter(ScalarType t) {
    switch (t) {
        case ScalarType::Int8:
        case ScalarType::Int16:
        case ScalarType::Int32:
        case ScalarType::Int64:
            return 'I';
        case ScalarType::UInt8:
        case ScalarType::UInt16:
        case ScalarType::UInt32:
        case ScalarType::UInt64:
            return 'U';
        case ScalarType::Float32:
        case ScalarType::Float64:
            return 'F';
    }
    return 'F';
}

// ---------------------------------------------------------------------------------------------
// Header

// Reads the values of a header line into the fields, creating them for FIELDS.
Expected<void> read_field_line(const std::string_view key,
                               const std::vector<std::string_view>& values,
                               std::vector<PcdField>& fields) {
    if (key == "FIELDS" || key == "COLUMNS") {
        fields.clear();
        for (std::string_view v : values) fields.push_back({std::string(v)});
        return {};
    }
    if (values.size() != fields.size())
        return make_error(
            cat(key, " lists ", values.size(), " values for ", fields.size(), " FIELDS"));
    for (std::size_t i = 0; i < values.size(); ++i) {
        if (key == "TYPE") {
            if (values[i].size() != 1)
                return make_error(cat("unknown TYPE ", quote(values[i]), " of field '",
                                      fields[i].name, "' (expected I, U or F)"));
            fields[i].type = values[i][0];
        } else {
            std::uint64_t v = 0;
            if (!parse_uint(values[i], v) || v == 0)
                return make_error(cat(key, " of field '", fields[i].name, "' is ", quote(values[i]),
                                      ", not a positive integer"));
            (key == "SIZE" ? fields[i].size : fields[i].count) = v;
        }
    }
    return {};
}

Expected<void> read_number_line(std::string_view key,
                                const std::vector<std::string_view>& values,
                                PcdHeader& h) {
    if (key == "VIEWPOINT") {
        if (values.size() != 7)
            return make_error(
                cat("VIEWPOINT has ", values.size(), " values, expected 7 (tx ty tz qw qx qy qz)"));
        for (std::size_t i = 0; i < 7; ++i)
            if (!parse_double(values[i], h.viewpoint[i]))
                return make_error(cat("VIEWPOINT value ", quote(values[i]), " is not a number"));
        return {};
    }
    std::uint64_t v = 0;
    if (values.size() != 1 || !parse_uint(values[0], v))
        return make_error(cat(key, " must be one non-negative integer"));
    if (key != "POINTS" && v > std::numeric_limits<std::uint32_t>::max())
        return make_error(cat(key, " ", v, " is larger than PCD allows (2^32 - 1)"));
    (key == "WIDTH" ? h.width : key == "HEIGHT" ? h.height : h.points) = v;
    return {};
}

// Checks the fields and computes the record layout.
Expected<void> finish_fields(PcdHeader& h) {
    if (h.fields.empty()) return make_error("header has no FIELDS line");
    std::uint64_t columns = 0;
    for (PcdField& f : h.fields) {
        if (!scalar_type(f.type, f.size))
            return make_error(cat("unknown type: field '", f.name, "' has TYPE ", f.type,
                                  " with SIZE ", f.size,
                                  " (expected I/U with SIZE 1 2 4 8, or F with SIZE 4 8)"));
        if (f.count > kMaxColumns || (columns += f.count) > kMaxColumns)
            return make_error(cat("header has more than ", kMaxColumns, " values per point"));
        f.offset = h.stride;
        h.stride += f.size * f.count;
    }
    return {};
}

Expected<void> finish_header(PcdHeader& h, bool has_width, bool has_points) {
    if (auto ok = finish_fields(h); !ok) return ok;
    if (h.data != "ascii" && h.data != "binary" && h.data != "binary_compressed")
        return make_error(
            cat("unknown DATA ", quote(h.data), " (expected ascii, binary or binary_compressed)"));
    // Old files may lack WIDTH/HEIGHT or POINTS; each implies the other, as in PCL.
    if (!has_width && !has_points) return make_error("header has neither WIDTH nor POINTS");
    if (!has_width) {
        if (h.points > std::numeric_limits<std::uint32_t>::max())
            return make_error(cat("POINTS ", h.points, " is larger than PCD allows (2^32 - 1)"));
        h.width = h.points;
        h.height = 1;
    }
    if (!has_points) h.points = h.width * h.height;
    if (h.width * h.height != h.points)
        return make_error(cat("WIDTH x HEIGHT = ", h.width, " x ", h.height,
                              " does not match POINTS ", h.points));
    return {};
}

Expected<PcdHeader> parse_header(std::string_view data) {
    PcdHeader h;
    bool has_width = false, has_points = false, has_data = false;
    std::size_t pos = 0;
    while (pos < data.size() && !has_data) {
        const std::size_t eol = std::min(data.find('\n', pos), data.size());
        const std::string_view line = data.substr(pos, eol - pos);
        pos = std::min(eol + 1, data.size());
        if (line.starts_with('#')) {
            if (auto o = parse_origin_comment(line.substr(1))) h.origin = o;
            continue;
        }
        const auto tokens = split_tokens(line);
        if (tokens.empty()) continue;
        const std::string_view key = tokens[0];
        const std::vector<std::string_view> values(tokens.begin() + 1, tokens.end());
        Expected<void> ok;
        if (key == "VERSION") {
        } else if (key == "FIELDS" || key == "COLUMNS" || key == "SIZE" || key == "TYPE" ||
                   key == "COUNT") {
            ok = read_field_line(key, values, h.fields);
        } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS" || key == "VIEWPOINT") {
            has_width |= key == "WIDTH";
            has_points |= key == "POINTS";
            ok = read_number_line(key, values, h);
        } else if (key == "DATA") {
            if (values.size() != 1) return make_error("DATA line must name one encoding");
            h.data = std::string(values[0]);
            h.data_begin = pos;
            has_data = true;
        } else {
            return make_error(cat("not a PCD header: unexpected line starting ", quote(key)));
        }
        if (!ok) return ok.error();
    }
    if (!has_data) return make_error("not a PCD file: the header has no DATA line");
    if (auto ok = finish_header(h, has_width, has_points); !ok) return ok.error();
    return h;
}

// Expands the header fields into scalar columns (name_0.. for COUNT > 1).
Expected<std::vector<PcdColumn>> make_columns(const PcdHeader& h) {
    std::vector<PcdColumn> cols;
    for (std::size_t j = 0; j < h.fields.size(); ++j) {
        const PcdField& f = h.fields[j];
        const ScalarType type = *scalar_type(f.type, f.size);
        for (std::uint64_t k = 0; k < f.count; ++k) {
            std::string name = f.name;
            if (f.count > 1) name.append("_").append(std::to_string(k));
            cols.push_back({std::move(name), type, static_cast<std::size_t>(f.size),
                            f.offset + k * f.size, j, k, f.name == "_"});
        }
    }
    std::unordered_set<std::string_view> seen;
    for (const PcdColumn& c : cols)
        if (!c.padding && !seen.insert(c.name).second)
            return make_error(cat("field '", c.name, "' appears twice"));
    return cols;
}

// ---------------------------------------------------------------------------------------------
// Data

std::vector<Field> allocate(const std::vector<PcdColumn>& cols, std::uint64_t n) {
    std::vector<Field> fields;
    for (const PcdColumn& c : cols)
        if (!c.padding) fields.emplace_back(c.name, c.type, static_cast<std::size_t>(n));
    return fields;
}

std::string truncated(const PcdHeader& h, std::size_t available) {
    return cat("truncated: header promises ", h.points, " points of ", h.stride,
               " bytes, file has ", available, " bytes of data");
}

bool is_blank(std::string_view line) {
    return next_token(line).empty();
}

Expected<std::vector<Field>> read_ascii(const PcdHeader& h,
                                        const std::vector<PcdColumn>& cols,
                                        std::string_view body) {
    // Every value takes at least one character and one separator: reject lying counts before
    // allocating anything.
    if (h.points > 0 && h.points > (body.size() / 2 + 1) / cols.size())
        return make_error(cat("truncated: header promises ", h.points, " points of ", cols.size(),
                              " values, the ascii data has only ", body.size(), " bytes"));
    std::vector<Field> fields = allocate(cols, h.points);
    for (std::uint64_t i = 0; i < h.points; ++i) {
        std::string_view line;
        while (is_blank(line)) {
            if (body.empty())
                return make_error(cat("truncated: header promises ", h.points,
                                      " points, the ascii data ends after ", i));
            const std::size_t eol = std::min(body.find('\n'), body.size());
            line = body.substr(0, eol);
            body.remove_prefix(std::min(eol + 1, body.size()));
        }
        std::size_t out = 0;
        for (const PcdColumn& c : cols) {
            const std::string_view token = next_token(line);
            if (token.empty())
                return make_error(cat("point ", i, " has fewer than the ", cols.size(),
                                      " values the header lists"));
            if (c.padding) continue;
            Field& f = fields[out++];
            std::byte* dst = f.bytes.data() + i * c.size;
            // PCL writes packed F rgb/rgba as the integer of its bits, to keep the colour.
            const bool packed =
                c.type == ScalarType::Float32 && (c.name == "rgb" || c.name == "rgba");
            if (!(packed && parse_scalar(token, ScalarType::UInt32, dst)) &&
                !parse_scalar(token, c.type, dst))
                return make_error(cat("point ", i, ", field '", c.name, "': cannot read ",
                                      quote(token), " as ", scalar_name(c.type)));
        }
        if (!next_token(line).empty())
            return make_error(
                cat("point ", i, " has more than the ", cols.size(), " values the header lists"));
    }
    return fields;
}

// Gathers the columns from `records`, where a column's values start at base(column) and follow
// each other every stride(column) bytes.
template <class Base, class Stride>
std::vector<Field> gather(const std::vector<PcdColumn>& cols,
                          std::uint64_t n,
                          const std::byte* records,
                          Base base,
                          Stride stride) {
    std::vector<Field> fields = allocate(cols, n);
    std::size_t out = 0;
    for (const PcdColumn& c : cols) {
        if (c.padding) continue;
        copy_strided(fields[out++].bytes.data(), c.size, records + base(c), stride(c), c.size,
                     static_cast<std::size_t>(n));
    }
    return fields;
}

Expected<std::vector<Field>> read_binary(const PcdHeader& h,
                                         const std::vector<PcdColumn>& cols,
                                         std::string_view body) {
    if (h.points > body.size() / h.stride) return make_error(truncated(h, body.size()));
    return gather(
        cols, h.points, reinterpret_cast<const std::byte*>(body.data()),
        [](const PcdColumn& c) { return c.offset; }, [&](const PcdColumn&) { return h.stride; });
}

// binary_compressed: uint32 compressed size, uint32 uncompressed size, LZF data that expands to
// the fields one after the other (all values of field 0, then of field 1, ...).
Expected<std::vector<Field>> read_compressed(const PcdHeader& h,
                                             const std::vector<PcdColumn>& cols,
                                             std::string_view body) {
    if (h.points == 0) return allocate(cols, 0);
    if (body.size() < 8)
        return make_error(
            cat("truncated: binary_compressed data needs an 8-byte size header, "
                "file has ",
                body.size(), " bytes of data"));
    std::uint32_t packed = 0, unpacked = 0;
    std::memcpy(&packed, body.data(), 4);
    std::memcpy(&unpacked, body.data() + 4, 4);
    body.remove_prefix(8);
    if (packed > body.size())
        return make_error(cat("truncated: binary_compressed block of ", packed, " bytes, file has ",
                              body.size(), " bytes after the sizes"));
    if (h.points > std::numeric_limits<std::uint32_t>::max() / h.stride ||
        unpacked != h.points * h.stride)
        return make_error(cat("binary_compressed data expands to ", unpacked,
                              " bytes, but the header promises ", h.points, " points of ", h.stride,
                              " bytes"));
    if (unpacked > std::uint64_t{packed} * kLzfMaxRatio)
        return make_error(cat("corrupt binary_compressed data: ", packed,
                              " LZF bytes cannot expand to ", unpacked));
    std::vector<std::byte> buf(unpacked);
    if (lzf_decompress(body.data(), packed, buf.data(), unpacked) != unpacked)
        return make_error(cat("corrupt binary_compressed data: LZF block of ", packed,
                              " bytes does not expand to the ", unpacked, " bytes promised"));
    // Field j's block starts at points * (offset of field j in a record).
    return gather(
        cols, h.points, buf.data(),
        [&](const PcdColumn& c) {
            return h.points * h.fields[c.field].offset + c.element * c.size;
        },
        [&](const PcdColumn& c) { return h.fields[c.field].count * c.size; });
}

Expected<PointCloud> parse_pcd_body(std::string_view data) {
    if (data.empty()) return make_error("empty file");
    auto header = parse_header(data);
    if (!header) return header.error();
    const PcdHeader& h = *header;
    auto cols = make_columns(h);
    if (!cols) return cols.error();
    const std::string_view body = data.substr(h.data_begin);
    auto fields = h.data == "ascii"    ? read_ascii(h, *cols, body)
                  : h.data == "binary" ? read_binary(h, *cols, body)
                                       : read_compressed(h, *cols, body);
    if (!fields) return fields.error();
    auto cloud = cloud_from_columns(std::move(*fields), h.origin);
    if (!cloud) return cloud;
    auto pose = pose_from_viewpoint(h.viewpoint);
    if (!pose) return pose.error();
    cloud->sensor_pose = *pose;
    if (h.height > 1 && h.points > 0) {  // otherwise unorganized, as cloud_from_columns left it
        cloud->width = static_cast<std::uint32_t>(h.width);
        cloud->height = static_cast<std::uint32_t>(h.height);
    }
    return cloud;
}

// ---------------------------------------------------------------------------------------------
// Writing

// A header field: `count` consecutive columns starting at `first`.
struct OutField {
    std::string name;
    std::size_t first;
    std::size_t count;
    std::size_t offset = 0;  // within a point record
};

// Columns name_0..name_{k-1} (k >= 2, one type) become one field of COUNT k again.
std::vector<OutField> group_columns(const std::vector<ColumnView>& cols) {
    std::vector<OutField> out;
    for (std::size_t i = 0; i < cols.size();) {
        const std::string& n = cols[i].name;
        std::size_t k = 1;
        // A run named __0, __1 would become "_", which PCD reads as padding.
        if (n.size() > 2 && n.ends_with("_0") && n != "__0") {
            const std::string base = n.substr(0, n.size() - 1);
            while (i + k < cols.size() && cols[i + k].type == cols[i].type &&
                   cols[i + k].name == base + std::to_string(k))
                ++k;
        }
        if (k > 1)
            out.push_back({n.substr(0, n.size() - 2), i, k});
        else
            out.push_back({n, i, 1});
        i += k;
    }
    return out;
}

std::string make_header(const PointCloud& cloud,
                        const std::vector<ColumnView>& cols,
                        const std::vector<OutField>& fields,
                        std::string_view encoding) {
    std::string h = "# .PCD v0.7 - Point Cloud Data file format\n";
    if (has_origin(cloud)) h.append("# ").append(origin_comment(cloud.origin)).append("\n");
    h.append("VERSION 0.7\nFIELDS");
    for (const OutField& f : fields) h.append(" ").append(f.name);
    h.append("\nSIZE");
    for (const OutField& f : fields) h.append(cat(' ', scalar_size(cols[f.first].type)));
    h.append("\nTYPE");
    for (const OutField& f : fields) h.append(cat(' ', pcd_type_letter(cols[f.first].type)));
    h.append("\nCOUNT");
    for (const OutField& f : fields) h.append(cat(' ', f.count));
    const bool organized = cloud.organized();
    h.append(cat("\nWIDTH ", organized ? std::size_t{cloud.width} : cloud.size(), "\nHEIGHT ",
                 organized ? cloud.height : 1u, "\nVIEWPOINT "));
    append_viewpoint(h, viewpoint_from_pose(cloud.sensor_pose));
    h.append(cat("\nPOINTS ", cloud.size(), "\nDATA ", encoding, "\n"));
    return h;
}

void write_ascii(std::string& out, const std::vector<ColumnView>& cols, std::size_t n) {
    out.reserve(out.size() + n * cols.size() * 10);
    for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t c = 0; c < cols.size(); ++c) {
            if (c) out.push_back(' ');
            const ColumnView& col = cols[c];
            const bool packed =
                col.type == ScalarType::Float32 && (col.name == "rgb" || col.name == "rgba");
            append_scalar(out, packed ? ScalarType::UInt32 : col.type, col.data + i * col.stride);
        }
        out.push_back('\n');
    }
}

// Lays the columns out as PCD records (interleaved) or as PCD's compressed field blocks.
std::vector<std::byte> scatter(const std::vector<ColumnView>& cols,
                               std::vector<OutField>& fields,
                               std::size_t n,
                               bool blocks) {
    std::size_t stride = 0;
    for (OutField& f : fields) {
        f.offset = stride;
        stride += f.count * scalar_size(cols[f.first].type);
    }
    std::vector<std::byte> buf(n * stride);
    for (const OutField& f : fields) {
        const std::size_t size = scalar_size(cols[f.first].type);
        for (std::size_t k = 0; k < f.count; ++k) {
            const ColumnView& c = cols[f.first + k];
            std::byte* dst = advance(buf.data(), (blocks ? n * f.offset : f.offset) + k * size);
            copy_strided(dst, blocks ? f.count * size : stride, c.data, c.stride, size, n);
        }
    }
    return buf;
}

Expected<void> append_compressed(std::string& out, const std::vector<std::byte>& raw) {
    if (raw.size() > std::numeric_limits<std::uint32_t>::max())
        return make_error(cat("cloud is too large for binary_compressed (", raw.size(),
                              " bytes; the format stores sizes in 32 bits)"));
    const auto unpacked = static_cast<std::uint32_t>(raw.size());
    // LZF grows incompressible data by at most one byte in 32.
    std::vector<std::byte> packed(raw.size() + raw.size() / 32 + 64);
    std::uint32_t packed_size = 0;
    if (!raw.empty()) {
        packed_size =
            lzf_compress(raw.data(), unpacked, packed.data(), static_cast<unsigned>(packed.size()));
        if (packed_size == 0) return make_error("LZF compression failed");
    }
    out.append(reinterpret_cast<const char*>(&packed_size), 4);
    out.append(reinterpret_cast<const char*>(&unpacked), 4);
    out.append(reinterpret_cast<const char*>(packed.data()), packed_size);
    return {};
}

}  // namespace

Expected<PointCloud> parse_pcd(std::string_view data, const std::string& name) {
    auto cloud = parse_pcd_body(data);
    if (!cloud) return make_error(cat(name, ": ", cloud.error().message));
    return cloud;
}

Expected<std::string> encode_pcd(const PointCloud& cloud, Encoding encoding) {
    if (encoding == Encoding::BinaryBigEndian)
        return make_error(
            "PCD has no big-endian encoding (use ascii, binary or binary_compressed)");
    if (std::string problem = check_consistency(cloud); !problem.empty())
        return make_error(std::move(problem));
    if (cloud.field("_"))
        return make_error("a field is named '_', which PCD readers skip as padding");
    auto columns = write_columns(cloud);
    if (!columns) return columns.error();
    const std::vector<ColumnView>& cols = columns->columns;
    std::vector<OutField> fields = group_columns(cols);
    const std::string_view name = encoding == Encoding::Ascii    ? "ascii"
                                  : encoding == Encoding::Binary ? "binary"
                                                                 : "binary_compressed";
    std::string out = make_header(cloud, cols, fields, name);
    const std::size_t n = cloud.size();
    if (encoding == Encoding::Ascii) {
        write_ascii(out, cols, n);
    } else if (encoding == Encoding::Binary) {
        const std::vector<std::byte> raw = scatter(cols, fields, n, false);
        out.append(reinterpret_cast<const char*>(raw.data()), raw.size());
    } else if (auto ok = append_compressed(out, scatter(cols, fields, n, true)); !ok) {
        return ok.error();
    }
    return out;
}

}  // namespace mapdiff::io
