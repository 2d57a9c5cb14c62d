// PLY (Stanford polygon format), ascii, binary_little_endian and binary_big_endian.
//
// Reading: the `vertex` element becomes the cloud: x y z (float or double; see the origin
// convention in scalar_columns.hpp) become the points, every other property a field of its
// type. Elements before the vertices (rare) are walked over, list properties included; elements
// after them (faces) are not read at all. Writing: the vertex element only. PLY has no place
// for an origin, an organized shape or a sensor pose, so the writer records them in comments
// ("comment mapdiff origin|organized|viewpoint ...") that other readers ignore.

#include <algorithm>
#include <bit>
#include <cstring>
#include <limits>

#include "mapdiff/io/cloud_io.hpp"
#include "mapdiff/io/scalar_columns.hpp"

namespace mapdiff::io {

using namespace detail;

namespace {

enum class PlyFormat { Ascii, Little, Big };

struct PlyProperty {
    std::string name;
    ScalarType type;                       // of the value, or of a list's items
    std::optional<ScalarType> list_count;  // set for `property list COUNT ITEM name`
};

struct PlyElement {
    std::string name;
    std::uint64_t count = 0;
    std::vector<PlyProperty> properties;
};

struct PlyHeader {
    std::optional<PlyFormat> format;
    std::vector<PlyElement> elements;
    std::size_t data_begin = 0;
    std::optional<Eigen::Vector3d> origin;
    std::optional<Viewpoint> viewpoint;
    std::uint64_t width = 0, height = 1;  // from "comment mapdiff organized W H"
};

std::optional<ScalarType> ply_type(std::string_view name) {
    struct Entry {
        std::string_view classic, sized;
        ScalarType type;
    };
    static constexpr Entry kTypes[] = {
        {"char", "int8", ScalarType::Int8},        {"uchar", "uint8", ScalarType::UInt8},
        {"short", "int16", ScalarType::Int16},     {"ushort", "uint16", ScalarType::UInt16},
        {"int", "int32", ScalarType::Int32},       {"uint", "uint32", ScalarType::UInt32},
        {"float", "float32", ScalarType::Float32}, {"double", "float64", ScalarType::Float64},
    };
    for (const Entry& e : kTypes)
        if (name == e.classic || name == e.sized) return e.type;
    return std::nullopt;
}

// The classic names, which every PLY reader knows.
std::optional<std::string_view> ply_type_name(ScalarType type) {
    switch (type) {
        case ScalarType::Int8:
            return "char";
        case ScalarType::UInt8:
            return "uchar";
        case ScalarType::Int16:
            return "short";
        case ScalarType::UInt16:
            return "ushort";
        case ScalarType::Int32:
            return "int";
        case ScalarType::UInt32:
            return "uint";
        case ScalarType::Float32:
            return "float";
        case ScalarType::Float64:
            return "double";
        case ScalarType::Int64:
        case ScalarType::UInt64:
            break;
    }
    return std::nullopt;
}

bool is_integer(ScalarType t) {
    return t != ScalarType::Float32 && t != ScalarType::Float64;
}

// ---------------------------------------------------------------------------------------------
// Header

// "comment mapdiff ..." lines written by encode_ply; anything else is an ordinary comment.
void read_comment(std::string_view body, PlyHeader& h) {
    if (auto o = parse_origin_comment(body)) {
        h.origin = o;
        return;
    }
    const auto t = split_tokens(body);
    if (t.size() == 4 && t[0] == "mapdiff" && t[1] == "organized") {
        std::uint64_t w = 0, hh = 0;
        if (parse_uint(t[2], w) && parse_uint(t[3], hh) && w <= UINT32_MAX && hh <= UINT32_MAX) {
            h.width = w;
            h.height = hh;
        }
    } else if (t.size() == 9 && t[0] == "mapdiff" && t[1] == "viewpoint") {
        Viewpoint v;
        for (std::size_t i = 0; i < v.size(); ++i)
            if (!parse_double(t[2 + i], v[i])) return;
        h.viewpoint = v;
    }
}

Expected<void> read_property(const std::vector<std::string_view>& t, PlyHeader& h) {
    if (h.elements.empty()) return make_error("header has a property before any element");
    PlyElement& el = h.elements.back();
    PlyProperty p;
    const bool list = t.size() == 5 && t[1] == "list";
    if (!list && t.size() != 3)
        return make_error(cat("malformed property line in element '", el.name, "'"));
    const std::string_view type_name = list ? t[3] : t[1];
    const auto type = ply_type(type_name);
    if (!type)
        return make_error(cat("unknown type ", quote(type_name), " of property ", quote(t.back()),
                              " (expected char uchar short ushort int uint "
                              "float double or int8..float64)"));
    p.type = *type;
    if (list) {
        p.list_count = ply_type(t[2]);
        if (!p.list_count || !is_integer(*p.list_count))
            return make_error(cat("list property ", quote(t[4]), " has count type ", quote(t[2]),
                                  "; expected an integer type"));
    }
    p.name = std::string(t.back());
    for (const PlyProperty& q : el.properties)
        if (q.name == p.name)
            return make_error(cat("element '", el.name, "' has property '", p.name, "' twice"));
    el.properties.push_back(std::move(p));
    return {};
}

Expected<void> read_header_line(std::string_view line, PlyHeader& h) {
    const auto t = split_tokens(line);
    if (t.empty()) return {};
    if (t[0] == "comment") {
        read_comment(line.substr(line.find("comment") + 7), h);
    } else if (t[0] == "obj_info") {
    } else if (t[0] == "format") {
        if (t.size() != 3) return make_error("malformed format line");
        if (t[1] == "ascii")
            h.format = PlyFormat::Ascii;
        else if (t[1] == "binary_little_endian")
            h.format = PlyFormat::Little;
        else if (t[1] == "binary_big_endian")
            h.format = PlyFormat::Big;
        else
            return make_error(cat("unknown format ", quote(t[1])));
    } else if (t[0] == "element") {
        std::uint64_t count = 0;
        if (t.size() != 3 || !parse_uint(t[2], count))
            return make_error("malformed element line (expected: element NAME COUNT)");
        h.elements.push_back({std::string(t[1]), count, {}});
    } else if (t[0] == "property") {
        return read_property(t, h);
    } else {
        return make_error(cat("unexpected header line starting ", quote(t[0])));
    }
    return {};
}

Expected<PlyHeader> parse_header(std::string_view data) {
    PlyHeader h;
    std::size_t pos = 0;
    bool first = true;
    while (pos < data.size()) {
        const std::size_t eol = std::min(data.find('\n', pos), data.size());
        std::string_view line = data.substr(pos, eol - pos);
        pos = std::min(eol + 1, data.size());
        if (line.ends_with('\r')) line.remove_suffix(1);
        if (first) {
            if (line != "ply") return make_error("not a PLY file: the first line is not 'ply'");
            first = false;
            continue;
        }
        std::string_view rest = line;
        if (next_token(rest) == "end_header") {
            if (!h.format) return make_error("header has no format line");
            h.data_begin = pos;
            return h;
        }
        if (auto ok = read_header_line(line, h); !ok) return ok.error();
    }
    return make_error("truncated: the header has no end_header line");
}

// ---------------------------------------------------------------------------------------------
// Data

// A cursor over the bytes after the header.
struct Body {
    std::string_view data;
    PlyFormat format;
    std::size_t pos = 0;
    std::size_t left() const { return data.size() - pos; }
    const std::byte* at() const { return reinterpret_cast<const std::byte*>(data.data() + pos); }
};

std::uint64_t row_size(const PlyElement& el) {
    std::uint64_t s = 0;
    for (const PlyProperty& p : el.properties) s += scalar_size(p.type);
    return s;
}

std::string truncated(const PlyElement& el, std::uint64_t row, std::size_t left) {
    return cat("truncated: element '", el.name, "' promises ", el.count, " rows of ", row,
               " bytes, file has ", left, " bytes of data left");
}

// The list length stored at b.at(); nullopt when negative or out of data.
std::optional<std::uint64_t> binary_list_length(const Body& b, ScalarType type) {
    const std::size_t size = scalar_size(type);
    if (b.left() < size) return std::nullopt;
    Field one("n", type, 1);
    std::memcpy(one.bytes.data(), b.at(), size);
    if (b.format == PlyFormat::Big) byteswap_values(one.bytes.data(), size, 1);
    const double n = one.get(0);
    if (n < 0) return std::nullopt;
    return static_cast<std::uint64_t>(n);
}

Expected<void> skip_binary(const PlyElement& el, Body& b) {
    const bool has_list = std::any_of(el.properties.begin(), el.properties.end(),
                                      [](const PlyProperty& p) { return p.list_count; });
    const std::uint64_t row = row_size(el);
    if (!has_list) {
        if (row > 0 && el.count > b.left() / row) return make_error(truncated(el, row, b.left()));
        b.pos += el.count * row;
        return {};
    }
    // Every row holds at least one list length, so this loop ends with the data.
    for (std::uint64_t i = 0; i < el.count; ++i) {
        for (const PlyProperty& p : el.properties) {
            std::uint64_t bytes = scalar_size(p.type);
            if (p.list_count) {
                const auto n = binary_list_length(b, *p.list_count);
                if (!n || *n > (b.left() - scalar_size(*p.list_count)) / bytes)
                    return make_error(cat("truncated or corrupt: list '", p.name, "' of ", el.name,
                                          " ", i, " runs past the end of the file"));
                bytes = scalar_size(*p.list_count) + *n * bytes;
            }
            if (bytes > b.left())
                return make_error(
                    cat("truncated: ", el.name, " ", i, " runs past the end of the file"));
            b.pos += bytes;
        }
    }
    return {};
}

Expected<void> skip_ascii(const PlyElement& el, Body& b) {
    std::string_view rest = b.data.substr(b.pos);
    for (std::uint64_t i = 0; i < el.count && !el.properties.empty(); ++i) {
        for (const PlyProperty& p : el.properties) {
            const std::string_view token = next_token(rest);
            std::uint64_t n = 0;
            if (token.empty())
                return make_error(cat("truncated: element '", el.name, "' promises ", el.count,
                                      " rows, the ascii data ends in row ", i));
            if (!p.list_count) continue;
            if (!parse_uint(token, n))
                return make_error(cat(el.name, " ", i, ": list length ", quote(token),
                                      " is not a non-negative integer"));
            for (std::uint64_t k = 0; k < n; ++k)
                if (next_token(rest).empty())
                    return make_error(cat("truncated: list '", p.name, "' of ", el.name, " ", i,
                                          " runs past the end of the file"));
        }
    }
    b.pos = b.data.size() - rest.size();
    return {};
}

std::vector<Field> allocate(const PlyElement& el) {
    std::vector<Field> fields;
    for (const PlyProperty& p : el.properties)
        fields.emplace_back(p.name, p.type, static_cast<std::size_t>(el.count));
    return fields;
}

Expected<std::vector<Field>> read_vertices_binary(const PlyElement& el, const Body& b) {
    const std::uint64_t row = row_size(el);
    if (el.count > 0 && (row == 0 || el.count > b.left() / row))
        return make_error(truncated(el, row, b.left()));
    std::vector<Field> fields = allocate(el);
    std::size_t offset = 0;
    for (Field& f : fields) {
        const std::size_t size = scalar_size(f.type);
        copy_strided(f.bytes.data(), size, b.at() + offset, row, size, f.size());
        if (b.format == PlyFormat::Big) byteswap_values(f.bytes.data(), size, f.size());
        offset += size;
    }
    return fields;
}

Expected<std::vector<Field>> read_vertices_ascii(const PlyElement& el, const Body& b) {
    const std::size_t per_row = el.properties.size();
    // Each value takes at least one character and a separator: reject lying counts early.
    if (el.count > 0 && (per_row == 0 || el.count > (b.left() / 2 + 1) / per_row))
        return make_error(cat("truncated: header promises ", el.count, " vertices of ", per_row,
                              " values, the ascii data has only ", b.left(), " bytes"));
    std::vector<Field> fields = allocate(el);
    std::string_view rest = b.data.substr(b.pos);
    for (std::uint64_t i = 0; i < el.count; ++i) {
        for (Field& f : fields) {
            const std::string_view token = next_token(rest);
            if (token.empty())
                return make_error(cat("truncated: header promises ", el.count,
                                      " vertices, the ascii data ends in vertex ", i));
            if (!parse_scalar(token, f.type, f.bytes.data() + i * scalar_size(f.type)))
                return make_error(cat("vertex ", i, ", property '", f.name, "': cannot read ",
                                      quote(token), " as ", scalar_name(f.type)));
        }
    }
    return fields;
}

Expected<std::vector<Field>> read_vertices(const PlyHeader& h, std::string_view data) {
    Body b{data.substr(h.data_begin), *h.format};
    for (const PlyElement& el : h.elements) {
        if (el.name != "vertex") {
            auto ok = b.format == PlyFormat::Ascii ? skip_ascii(el, b) : skip_binary(el, b);
            if (!ok) return ok.error();
            continue;
        }
        for (const PlyProperty& p : el.properties)
            if (p.list_count)
                return make_error(cat("vertex property '", p.name,
                                      "' is a list, which a point cloud cannot hold"));
        return b.format == PlyFormat::Ascii ? read_vertices_ascii(el, b)
                                            : read_vertices_binary(el, b);
    }
    return make_error("the header has no 'element vertex'");
}

Expected<PointCloud> parse_ply_body(std::string_view data) {
    if (data.empty()) return make_error("empty file");
    auto header = parse_header(data);
    if (!header) return header.error();
    const PlyHeader& h = *header;
    auto fields = read_vertices(h, data);
    if (!fields) return fields.error();
    auto cloud = cloud_from_columns(std::move(*fields), h.origin);
    if (!cloud) return cloud;
    // The mapdiff comments are advisory: one that does not fit the data is ignored.
    if (h.height > 1 && h.width * h.height == cloud->size()) {
        cloud->width = static_cast<std::uint32_t>(h.width);
        cloud->height = static_cast<std::uint32_t>(h.height);
    }
    if (h.viewpoint)
        if (auto pose = pose_from_viewpoint(*h.viewpoint)) cloud->sensor_pose = *pose;
    return cloud;
}

// ---------------------------------------------------------------------------------------------
// Writing

std::string make_header(const PointCloud& cloud,
                        const std::vector<ColumnView>& cols,
                        Encoding encoding) {
    std::string h = "ply\nformat ";
    h.append(encoding == Encoding::Ascii    ? "ascii"
             : encoding == Encoding::Binary ? "binary_little_endian"
                                            : "binary_big_endian");
    h.append(" 1.0\n");
    if (has_origin(cloud)) h.append("comment ").append(origin_comment(cloud.origin)).append("\n");
    if (cloud.organized())
        h.append(cat("comment mapdiff organized ", cloud.width, " ", cloud.height, "\n"));
    if (cloud.sensor_pose) {
        h.append("comment mapdiff viewpoint ");
        append_viewpoint(h, viewpoint_from_pose(cloud.sensor_pose));
        h.append("\n");
    }
    h.append(cat("element vertex ", cloud.size(), "\n"));
    for (const ColumnView& c : cols)
        h.append(cat("property ", *ply_type_name(c.type), " ", c.name, "\n"));
    h.append("end_header\n");
    return h;
}

void write_ascii(std::string& out, const std::vector<ColumnView>& cols, std::size_t n) {
    out.reserve(out.size() + n * cols.size() * 10);
    for (std::size_t i = 0; i < n; ++i) {
        for (std::size_t c = 0; c < cols.size(); ++c) {
            if (c) out.push_back(' ');
            append_scalar(out, cols[c].type, cols[c].data + i * cols[c].stride);
        }
        out.push_back('\n');
    }
}

void write_binary(std::string& out, const std::vector<ColumnView>& cols, std::size_t n, bool big) {
    std::size_t stride = 0;
    for (const ColumnView& c : cols) stride += scalar_size(c.type);
    std::vector<std::byte> rows(n * stride);
    std::size_t offset = 0;
    for (const ColumnView& c : cols) {
        const std::size_t size = scalar_size(c.type);
        copy_strided(advance(rows.data(), offset), stride, c.data, c.stride, size, n);
        if (big)
            for (std::size_t i = 0; i < n; ++i)
                byteswap_values(rows.data() + i * stride + offset, size, 1);
        offset += size;
    }
    out.append(reinterpret_cast<const char*>(rows.data()), rows.size());
}

}  // namespace

Expected<PointCloud> parse_ply(std::string_view data, const std::string& name) {
    auto cloud = parse_ply_body(data);
    if (!cloud) return make_error(cat(name, ": ", cloud.error().message));
    return cloud;
}

Expected<std::string> encode_ply(const PointCloud& cloud, Encoding encoding) {
    if (encoding == Encoding::BinaryCompressed)
        return make_error("PLY has no compressed encoding (use ascii, binary or big endian)");
    if (std::string problem = check_consistency(cloud); !problem.empty())
        return make_error(std::move(problem));
    auto columns = write_columns(cloud);
    if (!columns) return columns.error();
    const std::vector<ColumnView>& cols = columns->columns;
    for (const ColumnView& c : cols)
        if (!ply_type_name(c.type))
            return make_error(cat("field '", c.name, "' is ", scalar_name(c.type),
                                  ", which PLY cannot store (it has no 64-bit integers)"));
    std::string out = make_header(cloud, cols, encoding);
    if (encoding == Encoding::Ascii)
        write_ascii(out, cols, cloud.size());
    else
        write_binary(out, cols, cloud.size(), encoding == Encoding::BinaryBigEndian);
    return out;
}

}  // namespace mapdiff::io
