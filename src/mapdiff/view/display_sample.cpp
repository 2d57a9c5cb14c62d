#include "mapdiff/view/display_sample.hpp"

#include <algorithm>

namespace mapdiff::view {

namespace {

// Shares `budget` among the layers of one group in proportion to their size (Hamilton's method).
void share(std::span<const LayerSize> layers,
           const std::vector<std::size_t>& members,
           std::size_t budget,
           std::vector<std::size_t>& quota) {
    std::size_t total = 0;
    for (std::size_t i : members) total += layers[i].total;
    if (total <= budget) {
        for (std::size_t i : members) quota[i] = layers[i].total;
        return;
    }
    std::vector<std::pair<std::size_t, std::size_t>> remainders;  // (remainder, layer)
    std::size_t given = 0;
    for (std::size_t i : members) {
        // Fits 64 bits for layers below 2^32 points (the indices are uint32 anyway).
        const unsigned long long scaled = static_cast<unsigned long long>(layers[i].total) * budget;
        quota[i] = static_cast<std::size_t>(scaled / total);
        remainders.emplace_back(static_cast<std::size_t>(scaled % total), i);
        given += quota[i];
    }
    std::stable_sort(remainders.begin(), remainders.end(),
                     [](const auto& a, const auto& b) { return a.first > b.first; });
    for (std::size_t k = 0; given < budget; ++k, ++given) ++quota[remainders[k].second];
}

}  // namespace

std::vector<std::size_t> display_quota(std::span<const LayerSize> layers, std::size_t budget) {
    std::vector<std::size_t> quota(layers.size(), 0);
    std::vector<std::size_t> changed, unchanged;
    for (std::size_t i = 0; i < layers.size(); ++i)
        (layers[i].changed ? changed : unchanged).push_back(i);
    share(layers, changed, budget, quota);
    std::size_t used = 0;
    for (std::size_t i : changed) used += quota[i];
    share(layers, unchanged, budget - used, quota);
    return quota;
}

std::vector<std::uint32_t> even_indices(std::size_t n, std::size_t count) {
    count = std::min(count, n);
    std::vector<std::uint32_t> out(count);
    for (std::size_t k = 0; k < count; ++k)
        out[k] = static_cast<std::uint32_t>(static_cast<unsigned long long>(k) * n / count);
    return out;
}

}  // namespace mapdiff::view
