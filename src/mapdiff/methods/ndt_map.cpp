#include "mapdiff/methods/ndt_map.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cstring>
#include <fstream>
#include <sstream>

namespace mapdiff::ndt {

NdtMap build_map(const PointCloud& reference,
                 double voxel_size_m,
                 int min_points,
                 double min_eigen_ratio,
                 bool overlapped,
                 int threads) {
    NdtMap map;
    map.voxel_size_m = voxel_size_m;
    map.min_points = min_points;
    map.min_eigen_ratio = min_eigen_ratio;
    map.overlapped = overlapped;
    map.origin = reference.origin;
    map.cells = VoxelMap<NdtCell>(voxel_size_m);
    const int grids = overlapped ? 8 : 1;
    const auto half = static_cast<float>(voxel_size_m / 2);
    for (int g = 0; g < grids; ++g) {
        const VoxelKey o{g & 1, (g >> 1) & 1, (g >> 2) & 1};  // offset in half voxels
        const Eigen::Vector3f shift = Eigen::Vector3f(o.x, o.y, o.z) * half;
        PointCloud shifted;
        shifted.points.reserve(reference.size());
        for (const auto& p : reference.points) shifted.points.push_back(p - shift);
        const VoxelMap<NdtCell> grid =
            build_ndt_map(shifted, voxel_size_m, min_points, min_eigen_ratio, threads);
        for (std::size_t c = 0; c < grid.size(); ++c) {
            const VoxelKey& j = grid.keys()[c];
            const VoxelKey key =
                overlapped ? VoxelKey{2 * j.x + 1 + o.x, 2 * j.y + 1 + o.y, 2 * j.z + 1 + o.z} : j;
            NdtCell cell = grid.cells()[c];
            cell.mean += shift.cast<double>();
            map.cells[key] = cell;
        }
    }
    map.point_voxel.resize(reference.size());
    const float inv = map.cells.inv_voxel_size();
    for (std::size_t i = 0; i < reference.size(); ++i) {
        const auto& p = reference.points[i];
        map.point_voxel[i] =
            p.allFinite()
                ? static_cast<std::int32_t>(map.cells.index_of(map_key(map, voxel_key(p, inv))))
                : -1;
    }
    return map;
}

bool observed(const ScanCells& scan, const VoxelKey& base) {
    for (const VoxelKey& d : neighbourhood27())
        if (scan.cells.contains(base + d)) return true;
    return false;
}

// ---- model file ----

namespace {

constexpr char kMagic[8] = {'M', 'D', 'N', 'D', 'T', 'M', 'A', 'P'};
constexpr std::uint32_t kVersion = 2;  // 2 added the origin

template <class T>
void put(std::string& out, const T& v) {
    out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

struct Reader {
    std::string_view bytes;
    std::size_t at = 0;
    template <class T>
    bool get(T& v) {
        if (bytes.size() - at < sizeof(T)) return false;
        std::memcpy(&v, bytes.data() + at, sizeof(T));
        at += sizeof(T);
        return true;
    }
};

}  // namespace

std::string serialize(const NdtMap& map) {
    std::string out(kMagic, sizeof(kMagic));
    put(out, kVersion);
    put(out, map.voxel_size_m);
    put(out, static_cast<std::int32_t>(map.min_points));
    put(out, map.min_eigen_ratio);
    put(out, static_cast<std::uint8_t>(map.overlapped));
    for (int i = 0; i < 3; ++i) put(out, map.origin(i));
    put(out, static_cast<std::uint64_t>(map.cells.size()));
    for (std::size_t c = 0; c < map.cells.size(); ++c) {
        const VoxelKey& k = map.cells.keys()[c];
        const NdtCell& cell = map.cells.cells()[c];
        put(out, k.x);
        put(out, k.y);
        put(out, k.z);
        put(out, cell.count);
        for (int i = 0; i < 3; ++i) put(out, cell.mean(i));
        for (int r = 0; r < 3; ++r)
            for (int col = r; col < 3; ++col) put(out, cell.covariance(r, col));
    }
    put(out, static_cast<std::uint64_t>(map.point_voxel.size()));
    for (std::int32_t v : map.point_voxel) put(out, v);
    return out;
}

Expected<NdtMap> deserialize(std::string_view bytes, const std::string& name) {
    Reader in{bytes};
    const auto bad = [&](const std::string& what) {
        return make_error(name + ": not a mapdiff NDT model (" + what + ")");
    };
    if (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
        return bad("bad magic");
    in.at = sizeof(kMagic);
    std::uint32_t version = 0;
    if (!in.get(version)) return bad("truncated header");
    if (version != 1 && version != kVersion)
        return make_error(name + ": NDT model version " + std::to_string(version) +
                          " is not supported (this build reads versions 1 and 2)");
    NdtMap map;
    std::int32_t min_points = 0;
    std::uint8_t overlapped = 0;
    std::uint64_t n_cells = 0;
    if (!in.get(map.voxel_size_m) || !in.get(min_points) || !in.get(map.min_eigen_ratio) ||
        !in.get(overlapped))
        return bad("truncated header");
    if (version >= 2)
        for (int i = 0; i < 3; ++i)
            if (!in.get(map.origin(i))) return bad("truncated header");
    if (!in.get(n_cells)) return bad("truncated header");
    if (!map.origin.allFinite()) return bad("non-finite origin");
    if (!(map.voxel_size_m > 0) || !(map.min_eigen_ratio >= 0) || min_points < 1 || overlapped > 1)
        return bad("invalid header values");
    constexpr std::size_t kCellBytes = 3 * 4 + 4 + 9 * 8;
    if (n_cells > (bytes.size() - in.at) / kCellBytes) return bad("truncated cells");
    map.min_points = min_points;
    map.overlapped = overlapped != 0;
    map.cells = VoxelMap<NdtCell>(map.voxel_size_m);
    map.cells.reserve(n_cells);
    for (std::uint64_t c = 0; c < n_cells; ++c) {
        VoxelKey k;
        std::uint32_t count = 0;
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
        in.get(k.x);
        in.get(k.y);
        in.get(k.z);
        in.get(count);
        for (int i = 0; i < 3; ++i) in.get(mean(i));
        for (int r = 0; r < 3; ++r)
            for (int col = r; col < 3; ++col) {
                double v = 0;
                in.get(v);
                cov(r, col) = v;
                cov(col, r) = v;
            }
        if (!mean.allFinite() || !cov.allFinite()) return bad("non-finite cell");
        if (map.cells.contains(k)) return bad("duplicate cell");
        map.cells[k] = ndt_cell_from_moments(count, mean, cov, map.min_eigen_ratio);
    }
    std::uint64_t n_points = 0;
    if (!in.get(n_points) || n_points > (bytes.size() - in.at) / 4) return bad("truncated points");
    map.point_voxel.resize(n_points);
    for (auto& v : map.point_voxel) {
        in.get(v);
        if (v < -1 || v >= static_cast<std::int64_t>(n_cells)) return bad("bad point cell index");
    }
    if (in.at != bytes.size()) return bad("trailing bytes");
    return map;
}

Expected<void> save_model(const std::filesystem::path& path, const NdtMap& map) {
    const std::string bytes = serialize(map);
    std::filesystem::path tmp = path;
    tmp += ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        if (!out) return make_error(path.string() + ": cannot open for writing");
        out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        if (!out) return make_error(path.string() + ": write failed");
    }
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) return make_error(path.string() + ": " + ec.message());
    return {};
}

Expected<NdtMap> load_model(const std::filesystem::path& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return make_error(path.string() + ": cannot open");
    std::ostringstream buffer;
    buffer << in.rdbuf();
    return deserialize(buffer.str(), path.string());
}

std::string validate_cell_settings(double voxel_size_m, int min_points, double min_eigen_ratio) {
    if (!(voxel_size_m > 0)) return "voxel_size_m must be > 0";
    if (min_points < 3) return "min_points must be >= 3 (a 3D covariance needs them)";
    if (!(min_eigen_ratio > 0 && min_eigen_ratio <= 1)) return "min_eigen_ratio must be in (0, 1]";
    return {};
}

}  // namespace mapdiff::ndt
