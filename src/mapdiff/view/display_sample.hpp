#pragma once
// Which points a viewer shows when a result has more than it can draw fluidly: changed points
// first, then the unchanged ones, each layer thinned evenly by index. Deterministic: the same
// input gives the same subset, with no random draw.

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace mapdiff::view {

struct LayerSize {
    std::size_t total = 0;  // points in the layer
    bool changed = false;   // changed layers are served first
};

// How many points of each layer to show with at most `budget` points in all. Changed layers
// together get min(budget, their total); whatever is left goes to the unchanged ones. Within each
// group a shortfall is shared in proportion to layer size (largest remainders, ties to the earlier
// layer), so the quotas sum to min(budget, all points) and no quota exceeds its layer.
std::vector<std::size_t> display_quota(std::span<const LayerSize> layers, std::size_t budget);

// `count` of the indices 0..n-1 spread evenly, ascending: floor(k * n / count) for k < count.
// All of them when count >= n.
std::vector<std::uint32_t> even_indices(std::size_t n, std::size_t count);

}  // namespace mapdiff::view
