#include "mapdiff/methods/presence.hpp"

#include <limits>

namespace mapdiff {

void note_presence(Presence& memory, ChangeResult& result, float threshold_d2) {
    const std::size_t n = result.reference_observed.size();
    if (n == 0 || result.reference_score.size() != n) return;
    if (memory.seen.empty()) memory.seen.assign(n, 0);
    if (memory.seen.size() != n) return;
    for (Cluster& c : result.clusters) {
        if (c.appeared || c.members.empty()) continue;
        std::size_t in_place = 0;
        for (std::uint32_t m : c.members) in_place += m < n && memory.seen[m] > 0;
        c.seen_in_place = static_cast<float>(double(in_place) / double(c.members.size()));
    }
    constexpr auto kMax = std::numeric_limits<std::uint16_t>::max();
    for (std::size_t v = 0; v < n; ++v)
        if (result.reference_observed[v] && result.reference_score[v] <= threshold_d2 &&
            memory.seen[v] < kMax)
            ++memory.seen[v];
}

}  // namespace mapdiff
