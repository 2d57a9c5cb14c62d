#include "mapdiff/sim/scene.hpp"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numbers>
#include <sstream>

namespace mapdiff::sim {

void TriangleMesh::append(const TriangleMesh& other) {
    const int offset = static_cast<int>(vertices.size());
    vertices.insert(vertices.end(), other.vertices.begin(), other.vertices.end());
    for (const auto& t : other.triangles)
        triangles.push_back(t + Eigen::Vector3i::Constant(offset));
}

void Body::append(const Body& other) {
    mesh.append(other.mesh);
    spheres.insert(spheres.end(), other.spheres.begin(), other.spheres.end());
}

std::size_t Scene::triangle_count() const {
    std::size_t n = 0;
    for (const auto& b : bodies) n += b.mesh.triangles.size();
    return n;
}

Box3 bounds(const Body& body) {
    Box3 box;
    for (const auto& v : body.mesh.vertices) box.extend(v);
    for (const auto& s : body.spheres) {
        box.extend(s.center - Eigen::Vector3f::Constant(s.radius_m));
        box.extend(s.center + Eigen::Vector3f::Constant(s.radius_m));
    }
    return box;
}

TriangleMesh box_mesh(const Eigen::Vector3f& min, const Eigen::Vector3f& max) {
    return box_mesh(max - min, Eigen::Isometry3f(Eigen::Translation3f(0.5f * (min + max))));
}

TriangleMesh box_mesh(const Eigen::Vector3f& size_m, const Eigen::Isometry3f& pose) {
    TriangleMesh m;
    const Eigen::Vector3f h = 0.5f * size_m;
    for (int i = 0; i < 8; ++i)
        m.vertices.push_back(pose * Eigen::Vector3f((i & 1) ? h.x() : -h.x(),
                                                    (i & 2) ? h.y() : -h.y(),
                                                    (i & 4) ? h.z() : -h.z()));
    // Corner index bits: 1 = +x, 2 = +y, 4 = +z; two triangles per face, wound outward.
    const int faces[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                             {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
    for (const auto& f : faces) {
        m.triangles.emplace_back(f[0], f[1], f[2]);
        m.triangles.emplace_back(f[0], f[2], f[3]);
    }
    return m;
}

TriangleMesh quad_mesh(const Eigen::Vector3f& corner,
                       const Eigen::Vector3f& u,
                       const Eigen::Vector3f& v) {
    TriangleMesh m;
    m.vertices = {corner, corner + u, corner + u + v, corner + v};
    m.triangles = {{0, 1, 2}, {0, 2, 3}};
    return m;
}

TriangleMesh cylinder_mesh(const Eigen::Vector3f& base,
                           const Eigen::Vector3f& axis,
                           float radius_m,
                           int segments,
                           bool caps) {
    TriangleMesh m;
    segments = std::max(segments, 3);
    const Eigen::Vector3f w = axis.normalized();
    const Eigen::Vector3f u = w.unitOrthogonal(), v = w.cross(u);
    for (int i = 0; i < segments; ++i) {
        const float a =
            2.0f * std::numbers::pi_v<float> * static_cast<float>(i) / static_cast<float>(segments);
        const Eigen::Vector3f r = radius_m * (std::cos(a) * u + std::sin(a) * v);
        m.vertices.push_back(base + r);
        m.vertices.push_back(base + axis + r);
    }
    for (int i = 0; i < segments; ++i) {
        const int j = (i + 1) % segments;
        m.triangles.emplace_back(2 * i, 2 * j, 2 * j + 1);
        m.triangles.emplace_back(2 * i, 2 * j + 1, 2 * i + 1);
    }
    if (caps) {
        const int c0 = static_cast<int>(m.vertices.size());
        m.vertices.push_back(base);
        m.vertices.push_back(base + axis);
        for (int i = 0; i < segments; ++i) {
            const int j = (i + 1) % segments;
            m.triangles.emplace_back(c0, 2 * j, 2 * i);
            m.triangles.emplace_back(c0 + 1, 2 * i + 1, 2 * j + 1);
        }
    }
    return m;
}

TriangleMesh transformed(const TriangleMesh& mesh, const Eigen::Isometry3f& pose) {
    TriangleMesh m = mesh;
    for (auto& v : m.vertices) v = pose * v;
    return m;
}

Body person_body(std::int32_t object_id, float height_m, const Eigen::Isometry3f& pose) {
    // Proportions of an adult (legs ~47 % of height, head ~13 %), coarse but person-sized.
    const float s = height_m / 1.75f;
    Body b;
    b.object_id = object_id;
    const Eigen::Vector3f up(0, 0, 1);
    for (float side : {-1.0f, 1.0f}) {
        b.mesh.append(cylinder_mesh({0, side * 0.1f * s, 0}, up * 0.82f * s, 0.07f * s, 16, true));
        b.mesh.append(
            cylinder_mesh({0, side * 0.24f * s, 0.78f * s}, up * 0.62f * s, 0.045f * s, 12, true));
    }
    b.mesh.append(box_mesh(Eigen::Vector3f(0.22f, 0.38f, 0.62f) * s,
                           Eigen::Isometry3f(Eigen::Translation3f(0, 0, 1.13f * s))));
    b.mesh.append(cylinder_mesh({0, 0, 1.44f * s}, up * 0.08f * s, 0.05f * s, 12, false));
    b.spheres.push_back({Eigen::Vector3f(0, 0, 1.63f * s), 0.11f * s});
    b.mesh = transformed(b.mesh, pose);
    for (auto& sp : b.spheres) sp.center = pose * sp.center;
    return b;
}

// ---- PLY faces ----------------------------------------------------------------------------

namespace {

struct PlyProp {
    std::string name, type, count_type;  // count_type non-empty for lists
};
struct PlyElem {
    std::string name;
    std::size_t count = 0;
    std::vector<PlyProp> props;
};

std::size_t type_size(const std::string& t) {
    if (t == "char" || t == "uchar" || t == "int8" || t == "uint8") return 1;
    if (t == "short" || t == "ushort" || t == "int16" || t == "uint16") return 2;
    if (t == "int" || t == "uint" || t == "float" || t == "int32" || t == "uint32" ||
        t == "float32")
        return 4;
    if (t == "double" || t == "float64") return 8;
    return 0;
}

// Reads one binary scalar of PLY type `t` at `p`, swapping bytes when the file's order differs.
double read_binary(const char* p, const std::string& t, bool swap) {
    unsigned char b[8];
    const std::size_t n = type_size(t);
    std::memcpy(b, p, n);
    if (swap) std::reverse(b, b + n);
    auto as = [&](auto v) {
        std::memcpy(&v, b, sizeof v);
        return static_cast<double>(v);
    };
    if (t == "char" || t == "int8") return as(std::int8_t{});
    if (t == "uchar" || t == "uint8") return as(std::uint8_t{});
    if (t == "short" || t == "int16") return as(std::int16_t{});
    if (t == "ushort" || t == "uint16") return as(std::uint16_t{});
    if (t == "int" || t == "int32") return as(std::int32_t{});
    if (t == "uint" || t == "uint32") return as(std::uint32_t{});
    if (t == "float" || t == "float32") return as(float{});
    return as(double{});
}

// A cursor over the body: ASCII tokens or binary scalars.
struct Reader {
    std::string_view data;
    std::size_t pos = 0;
    bool ascii = true, swap = false;

    bool next(const std::string& type, double& out) {
        if (ascii) {
            while (pos < data.size() && std::isspace(static_cast<unsigned char>(data[pos]))) ++pos;
            const char* b = data.data() + pos;
            const char* e = data.data() + data.size();
            auto [end, ec] = std::from_chars(b, e, out);
            if (ec != std::errc()) return false;
            pos += static_cast<std::size_t>(end - b);
            return true;
        }
        const std::size_t n = type_size(type);
        if (pos + n > data.size()) return false;
        out = read_binary(data.data() + pos, type, swap);
        pos += n;
        return true;
    }
};

Expected<std::vector<PlyElem>> parse_header(std::string_view data,
                                            const std::string& name,
                                            Reader& reader) {
    const auto end = data.find("end_header");
    if (data.substr(0, 3) != "ply" || end == std::string_view::npos)
        return make_error(name + ": not a PLY file");
    std::istringstream header{std::string(data.substr(0, end))};
    std::vector<PlyElem> elems;
    std::string line;
    while (std::getline(header, line)) {
        std::istringstream ls(line);
        std::string key;
        ls >> key;
        if (key == "format") {
            std::string f;
            ls >> f;
            reader.ascii = f == "ascii";
            const bool big = f == "binary_big_endian";
            if (!reader.ascii && !big && f != "binary_little_endian")
                return make_error(name + ": unknown PLY format '" + f + "'");
            reader.swap = !reader.ascii && (big != (std::endian::native == std::endian::big));
        } else if (key == "element") {
            PlyElem e;
            ls >> e.name >> e.count;
            if (!ls) return make_error(name + ": malformed element line");
            elems.push_back(e);
        } else if (key == "property") {
            if (elems.empty()) return make_error(name + ": property before any element");
            PlyProp p;
            ls >> p.type;
            if (p.type == "list") ls >> p.count_type >> p.type;
            ls >> p.name;
            if (!ls || type_size(p.type) == 0 ||
                (!p.count_type.empty() && type_size(p.count_type) == 0))
                return make_error(name + ": malformed property line '" + line + "'");
            elems.back().props.push_back(p);
        }
    }
    std::size_t body = data.find('\n', end);
    reader.data = data;
    reader.pos = body == std::string_view::npos ? data.size() : body + 1;
    return elems;
}

Expected<void> read_element(const PlyElem& e,
                            Reader& r,
                            TriangleMesh& mesh,
                            const std::string& name) {
    const bool is_vertex = e.name == "vertex", is_face = e.name == "face";
    int xi = -1, yi = -1, zi = -1;
    for (std::size_t k = 0; k < e.props.size(); ++k) {
        const auto& n = e.props[k].name;
        if (n == "x") xi = static_cast<int>(k);
        if (n == "y") yi = static_cast<int>(k);
        if (n == "z") zi = static_cast<int>(k);
    }
    if (is_vertex && (xi < 0 || yi < 0 || zi < 0))
        return make_error(name + ": vertex element lacks x, y or z");
    const Error truncated{name + ": truncated in element '" + e.name + "'"};
    for (std::size_t row = 0; row < e.count; ++row) {
        Eigen::Vector3f v = Eigen::Vector3f::Zero();
        for (std::size_t k = 0; k < e.props.size(); ++k) {
            const PlyProp& p = e.props[k];
            double value = 0;
            if (p.count_type.empty()) {
                if (!r.next(p.type, value)) return truncated;
                if (static_cast<int>(k) == xi) v.x() = static_cast<float>(value);
                if (static_cast<int>(k) == yi) v.y() = static_cast<float>(value);
                if (static_cast<int>(k) == zi) v.z() = static_cast<float>(value);
                continue;
            }
            double count = 0;
            if (!r.next(p.count_type, count) || count < 0 || count > 1e6) return truncated;
            std::vector<int> idx(static_cast<std::size_t>(count));
            for (auto& i : idx) {
                if (!r.next(p.type, value)) return truncated;
                i = static_cast<int>(value);
            }
            if (is_face && (p.name == "vertex_indices" || p.name == "vertex_index"))
                for (std::size_t t = 2; t < idx.size(); ++t)  // fan
                    mesh.triangles.emplace_back(idx[0], idx[t - 1], idx[t]);
        }
        if (is_vertex) mesh.vertices.push_back(v);
    }
    return {};
}

}  // namespace

Expected<TriangleMesh> parse_ply_mesh(std::string_view data, const std::string& name) {
    Reader reader;
    auto elems = parse_header(data, name, reader);
    if (!elems) return elems.error();
    TriangleMesh mesh;
    for (const PlyElem& e : *elems)
        if (auto ok = read_element(e, reader, mesh, name); !ok) return ok.error();
    const int n = static_cast<int>(mesh.vertices.size());
    for (const auto& t : mesh.triangles)
        if ((t.array() < 0).any() || (t.array() >= n).any())
            return make_error(name + ": a face refers to a vertex that does not exist");
    if (mesh.triangles.empty()) return make_error(name + ": no faces");
    return mesh;
}

Expected<TriangleMesh> read_ply_mesh(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return make_error(path.string() + ": cannot open");
    std::stringstream s;
    s << in.rdbuf();
    return parse_ply_mesh(s.str(), path.string());
}

}  // namespace mapdiff::sim
