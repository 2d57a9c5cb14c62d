#include "mapdiff/methods/gmm_model_file.hpp"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <sstream>
#include <vector>

namespace mapdiff::gmm {

namespace {

constexpr const char* kMagic = "mapdiff-gmm-model";

// Concatenation by append: GCC 12 warns falsely (-Wrestrict) on "literal" + std::string.
std::string cat(std::initializer_list<std::string_view> parts) {
    std::string out;
    for (std::string_view p : parts) out.append(p);
    return out;
}

void line(std::string& out, std::string_view key, std::initializer_list<double> values) {
    out.append(key);
    char buffer[32];
    for (double v : values) {
        std::snprintf(buffer, sizeof buffer, " %.17g", v);
        out.append(key.empty() && out.back() == '\n' ? buffer + 1 : buffer);
    }
    out.push_back('\n');
}

// Reads the text line by line; each line is a key and numbers, checked as they are read.
struct Reader {
    std::string_view text;
    std::size_t at = 0;
    int number = 0;  // current line, from 1
    std::string problem;

    bool next(std::vector<std::string_view>& words) {
        words.clear();
        if (at >= text.size()) return false;
        std::size_t end = text.find('\n', at);
        if (end == std::string_view::npos) end = text.size();
        std::string_view l = text.substr(at, end - at);
        at = end + 1;
        ++number;
        std::size_t i = 0;
        while (i < l.size()) {
            while (i < l.size() && (l[i] == ' ' || l[i] == '\t' || l[i] == '\r')) ++i;
            std::size_t j = i;
            while (j < l.size() && l[j] != ' ' && l[j] != '\t' && l[j] != '\r') ++j;
            if (j > i) words.push_back(l.substr(i, j - i));
            i = j;
        }
        return true;
    }
    bool fail(std::string what) {
        problem = cat({"line ", std::to_string(number), ": ", what});
        return false;
    }
    // A line "key v1 .. vn" of finite numbers.
    bool numbers(std::string_view key, std::size_t n, double* out) {
        std::vector<std::string_view> w;
        if (!next(w)) return fail(std::string("missing '").append(key).append("'"));
        if (!key.empty() && (w.empty() || w[0] != key))
            return fail(std::string("expected '").append(key).append("'"));
        const std::size_t first = key.empty() ? 0 : 1;
        if (w.size() != first + n) return fail(std::to_string(n).append(" numbers expected"));
        for (std::size_t i = 0; i < n; ++i) {
            std::string_view s = w[first + i];
            const auto r = std::from_chars(s.data(), s.data() + s.size(), out[i]);
            if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(out[i]))
                return fail(cat({"'", s, "' is not a finite number"}));
        }
        return true;
    }
    bool integer(std::string_view key, double lo, double hi, double& v) {
        if (!numbers(key, 1, &v)) return false;
        if (v != std::floor(v) || v < lo || v > hi)
            return fail(std::string(key).append(" out of range"));
        return true;
    }
};

// Version 3's lines on how the reference's points were filtered before the fit.
bool read_filters(Reader& in, gmm_sdp::Model& m) {
    double sensor = 0, veil = 0, grow = 0;
    gmm_sdp::Config& c = m.built_with;
    if (!in.integer("reference_sensor", 0, 1, sensor) || !in.integer("veil_filter", 0, 1, veil) ||
        !in.integer("veil_grow", 0, 1, grow) ||
        !in.numbers("veil_angle_deg", 1, &c.veil_angle_deg) ||
        !in.numbers("min_range_m", 1, &c.min_range_m))
        return false;
    m.reference_sensor = sensor == 1;
    c.veil_filter = veil == 1;
    c.veil_grow = grow == 1;
    if (!(c.veil_angle_deg > 0 && c.veil_angle_deg < 90))
        return in.fail("veil_angle_deg must be in (0, 90)");
    if (!(c.min_range_m >= 0)) return in.fail("min_range_m must be >= 0");
    return true;
}

// Version 4's reference rays: "view N SX SY SZ A", then N lines of unit directions.
bool read_view(Reader& in, gmm_sdp::Model& m) {
    double v[5];
    if (!in.numbers("view", 5, v)) return false;
    if (v[0] != std::floor(v[0]) || v[0] < 0 || v[0] > 2e9)
        return in.fail("view count out of range");
    if (v[0] == 0) return true;
    if (!(v[4] > 0 && v[4] < 180)) return in.fail("view angle must be in (0, 180)");
    // Grown as read, not sized by the count: a corrupt count ends at the file's end, unallocated.
    std::vector<Eigen::Vector3f> units;
    std::vector<std::string_view> w;
    for (auto n = static_cast<std::size_t>(v[0]); n > 0; --n) {
        Eigen::Vector3f u;
        if (!in.next(w)) return in.fail("missing view directions");
        if (w.size() != 3) return in.fail("3 numbers expected");
        for (int k = 0; k < 3; ++k) {
            const auto r = std::from_chars(w[k].data(), w[k].data() + w[k].size(), u[k]);
            if (r.ec != std::errc() || r.ptr != w[k].data() + w[k].size() || !std::isfinite(u[k]))
                return in.fail(cat({"'", w[k], "' is not a finite number"}));
        }
        if (std::abs(u.squaredNorm() - 1.0f) > 1e-4f) return in.fail("view direction not a unit");
        units.push_back(u);
    }
    m.reference_view = std::make_shared<const SampledDirections>(SampledDirections::from_directions(
        units,
        Eigen::Vector3f(static_cast<float>(v[1]), static_cast<float>(v[2]),
                        static_cast<float>(v[3])),
        v[4]));
    return true;
}

}  // namespace

std::string serialize(const gmm_sdp::Model& m) {
    std::string out(kMagic);
    out.append(" ").append(std::to_string(kModelVersion)).append("\n");
    const gmm_sdp::Config& c = m.built_with;
    line(out, "voxel_size_m", {c.voxel_size_m});
    line(out, "tile_size_m", {c.tile_size_m});
    line(out, "max_points", {static_cast<double>(c.max_points)});
    line(out, "min_sigma_m", {c.min_sigma_m});
    line(out, "max_components", {static_cast<double>(c.max_components)});
    line(out, "split_attempts", {static_cast<double>(c.split_attempts)});
    line(out, "split_by_mass", {c.split_by_mass ? 1.0 : 0.0});
    line(out, "max_em_iterations", {static_cast<double>(c.max_em_iterations)});
    line(out, "em_tolerance", {c.em_tolerance});
    line(out, "reference_sensor", {m.reference_sensor ? 1.0 : 0.0});
    line(out, "veil_filter", {c.veil_filter ? 1.0 : 0.0});
    line(out, "veil_grow", {c.veil_grow ? 1.0 : 0.0});
    line(out, "veil_angle_deg", {c.veil_angle_deg});
    line(out, "min_range_m", {c.min_range_m});
    line(out, "origin", {m.origin.x(), m.origin.y(), m.origin.z()});
    line(out, "reference_points", {static_cast<double>(m.reference_size)});
    line(out, "em_points", {static_cast<double>(m.em_points)});
    line(out, "tiles", {static_cast<double>(m.tiles)});
    line(out, "cost", {m.cost});
    line(out, "log_likelihood", {m.log_likelihood});
    line(out, "em_iterations", {static_cast<double>(m.em_iterations)});
    line(out, "components", {static_cast<double>(m.mixture.size())});
    for (const Component& g : m.mixture) {
        const Eigen::Matrix3d& s = g.covariance;
        line(out, "",
             {g.weight, g.mean.x(), g.mean.y(), g.mean.z(), s(0, 0), s(0, 1), s(0, 2), s(1, 1),
              s(1, 2), s(2, 2)});
    }
    // The reference's rays (field_of_view), each unit direction as floats (9 digits: exact).
    const std::shared_ptr<const SampledDirections>& view = m.reference_view;
    const Eigen::Vector3f s = view ? view->sensor() : Eigen::Vector3f::Zero();
    line(out, "view",
         {view ? static_cast<double>(view->size()) : 0.0, s.x(), s.y(), s.z(),
          view ? view->angle_deg() : 0.0});
    if (view)
        for (const Eigen::Vector3f& u : view->directions()) {
            char buffer[64];
            std::snprintf(buffer, sizeof buffer, "%.9g %.9g %.9g\n", u.x(), u.y(), u.z());
            out.append(buffer);
        }
    out.append("end\n");
    return out;
}

Expected<gmm_sdp::Model> deserialize(std::string_view text, const std::string& name) {
    const auto bad = [&](const std::string& what) {
        return make_error(cat({name, ": not a valid mapdiff gmm-sdp model (", what, ")"}));
    };
    Reader in;
    in.text = text;
    std::vector<std::string_view> w;
    if (!in.next(w) || w.size() != 2 || w[0] != kMagic) return bad("line 1: bad magic");
    int version = 0;
    for (int v = 2; v <= kModelVersion; ++v)
        if (w[1] == std::to_string(v)) version = v;
    if (version == 0)
        return make_error(cat({name, ": gmm-sdp model version ", w[1],
                               " is not supported (this build reads versions 2 to ",
                               std::to_string(kModelVersion), ")"}));
    const bool filters = version >= 3;
    gmm_sdp::Model m;
    gmm_sdp::Config& c = m.built_with;
    double max_points = 0, max_components = 0, attempts = 0, iterations = 0, k = 0;
    double by_mass = 0;  // version 4's code ranked splits by the per-point gap
    double ref = 0, em_points = 0, em_iterations = 0, tiles = 0;
    const double big = 9.0e15;  // integers exact in double
    if (!in.numbers("voxel_size_m", 1, &c.voxel_size_m) ||
        !in.numbers("tile_size_m", 1, &c.tile_size_m) ||
        !in.integer("max_points", 0, 2e9, max_points) ||
        !in.numbers("min_sigma_m", 1, &c.min_sigma_m) ||
        !in.integer("max_components", 1, 4096, max_components) ||
        !in.integer("split_attempts", 1, 2e9, attempts) ||
        (version >= 5 && !in.integer("split_by_mass", 0, 1, by_mass)) ||
        !in.integer("max_em_iterations", 1, 2e9, iterations) ||
        !in.numbers("em_tolerance", 1, &c.em_tolerance) || (filters && !read_filters(in, m)) ||
        !in.numbers("origin", 3, m.origin.data()) || !in.integer("reference_points", 0, big, ref) ||
        !in.integer("em_points", 0, big, em_points) || !in.integer("tiles", 0, big, tiles) ||
        !in.numbers("cost", 1, &m.cost) || !in.numbers("log_likelihood", 1, &m.log_likelihood) ||
        !in.integer("em_iterations", 0, 2e9, em_iterations) ||
        !in.integer("components", 1, kMaxComponents, k))
        return bad(in.problem);
    c.max_points = static_cast<int>(max_points);
    c.max_components = static_cast<int>(max_components);
    c.split_attempts = static_cast<int>(attempts);
    c.split_by_mass = by_mass == 1;
    c.max_em_iterations = static_cast<int>(iterations);
    m.reference_size = static_cast<std::size_t>(ref);
    m.em_points = static_cast<std::size_t>(em_points);
    m.em_iterations = static_cast<int>(em_iterations);
    m.tiles = static_cast<std::size_t>(tiles);
    double total = 0;
    for (int i = 0; i < static_cast<int>(k); ++i) {
        double v[10];
        if (!in.numbers("", 10, v)) return bad(in.problem);
        Component g;
        g.weight = v[0];
        g.mean = Eigen::Vector3d(v[1], v[2], v[3]);
        g.covariance << v[4], v[5], v[6], v[5], v[7], v[8], v[6], v[8], v[9];
        if (!(g.weight > 0)) return bad(cat({"line ", std::to_string(in.number), ": weight <= 0"}));
        std::vector<Prepared> check;
        if (!prepare({g}, check))
            return bad(
                cat({"line ", std::to_string(in.number), ": covariance not positive definite"}));
        total += g.weight;
        m.mixture.push_back(g);
    }
    if (std::abs(total - 1) > 1e-9) return bad("weights do not sum to 1");
    if (version >= 4 && !read_view(in, m)) return bad(in.problem);
    if (!in.next(w) || w.size() != 1 || w[0] != "end") return bad("missing 'end'");
    while (in.next(w))
        if (!w.empty()) return bad(cat({"line ", std::to_string(in.number), ": text after 'end'"}));
    if (!(c.voxel_size_m >= 0) || !(c.tile_size_m >= 0) || !(c.min_sigma_m > 0) ||
        !(c.em_tolerance > 0))
        return bad("invalid build settings");
    return m;
}

Expected<void> save_model(const std::filesystem::path& path, const gmm_sdp::Model& model) {
    const std::string text = serialize(model);
    std::filesystem::path tmp = path;
    tmp += ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) return make_error(cat({path.string(), ": cannot open for writing"}));
        out.write(text.data(), static_cast<std::streamsize>(text.size()));
        if (!out) return make_error(cat({path.string(), ": write failed"}));
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) return make_error(cat({path.string(), ": ", ec.message()}));
    return {};
}

Expected<gmm_sdp::Model> load_model(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return make_error(cat({path.string(), ": cannot open"}));
    std::ostringstream buffer;
    buffer << in.rdbuf();
    return deserialize(buffer.str(), path.string());
}

}  // namespace mapdiff::gmm
