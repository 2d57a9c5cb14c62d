#include "mapdiff/methods/gmm_tiles.hpp"

#include <algorithm>
#include <cstdio>
#include <tuple>
#include <vector>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/voxel.hpp"

namespace mapdiff::gmm {

namespace {

VoxelKey column_key(const Eigen::Vector3f& p, float inv) {
    VoxelKey k = voxel_key(p, inv);
    k.z = 0;
    return k;
}

// The finite points grouped by tile, tiles in key order, points in input order within a tile.
std::vector<std::vector<Eigen::Vector3f>> group_by_tile(std::span<const Eigen::Vector3f> points,
                                                        double tile_size_m) {
    const auto inv = static_cast<float>(1.0 / tile_size_m);
    std::vector<std::pair<VoxelKey, std::uint32_t>> keyed;
    keyed.reserve(points.size());
    for (std::size_t t = 0; t < points.size(); ++t)
        if (points[t].allFinite())
            keyed.push_back({column_key(points[t], inv), static_cast<std::uint32_t>(t)});
    const auto as_tuple = [](const VoxelKey& k) { return std::tie(k.x, k.y, k.z); };
    std::stable_sort(keyed.begin(), keyed.end(), [&](const auto& a, const auto& b) {
        return as_tuple(a.first) < as_tuple(b.first);
    });
    std::vector<std::vector<Eigen::Vector3f>> tiles;
    for (std::size_t j = 0; j < keyed.size(); ++j) {
        if (j == 0 || !(keyed[j].first == keyed[j - 1].first)) tiles.emplace_back();
        tiles.back().push_back(points[keyed[j].second]);
    }
    return tiles;
}

Expected<SplitEmResult> fit_tile(std::span<const Eigen::Vector3f> points,
                                 const SplitEmSettings& settings) {
    if (static_cast<double>(points.size()) >= 2 * settings.em.min_component_points) {
        RunContext one;
        one.threads = 1;
        return split_em(points, settings, one);
    }
    SplitEmResult r;
    r.mixture = {sample_component(points, settings.em.min_variance_m2)};
    return r;
}

}  // namespace

Expected<TiledResult> split_em_tiled(std::span<const Eigen::Vector3f> points,
                                     const SplitEmSettings& settings,
                                     double tile_size_m,
                                     const RunContext& ctx) {
    TiledResult out;
    if (tile_size_m <= 0) {
        auto fit = split_em(points, settings, ctx);
        if (!fit) return fit.error();
        out.fit = std::move(*fit);
        out.tiles = 1;
        return out;
    }
    const std::vector<std::vector<Eigen::Vector3f>> tiles = group_by_tile(points, tile_size_m);
    std::size_t total = 0;
    for (const auto& t : tiles) total += t.size();
    if (total < 2 * static_cast<std::size_t>(settings.em.min_component_points))
        return make_error(std::string("too few points for a Gaussian mixture (")
                              .append(std::to_string(total))
                              .append(")"));
    std::vector<Expected<SplitEmResult>> fits(tiles.size(), make_error("not fitted"));
    parallel_for_chunks(
        tiles.size(), ctx.threads,
        [&](std::size_t begin, std::size_t end) {
            for (std::size_t i = begin; i < end; ++i) fits[i] = fit_tile(tiles[i], settings);
        },
        1);
    for (std::size_t i = 0; i < tiles.size(); ++i) {
        if (!fits[i]) return fits[i].error();
        const double share = static_cast<double>(tiles[i].size()) / static_cast<double>(total);
        for (Component c : fits[i]->mixture) {
            c.weight *= share;
            out.fit.mixture.push_back(c);
        }
        out.fit.cost += fits[i]->cost;
        out.fit.log_likelihood += fits[i]->log_likelihood;
        out.fit.em_iterations += fits[i]->em_iterations;
    }
    out.tiles = tiles.size();
    char line[96];
    std::snprintf(line, sizeof line, "split-EM: %zu tiles, %zu components", out.tiles,
                  out.fit.mixture.size());
    ctx.report(line, 1.0);
    return out;
}

}  // namespace mapdiff::gmm
