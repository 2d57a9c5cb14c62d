#include "mapdiff/core/change_result.hpp"

#include <numeric>

namespace mapdiff {

std::size_t ChangeResult::scan_changed_count() const {
    return std::accumulate(scan_change.begin(), scan_change.end(), std::size_t{0});
}

std::size_t ChangeResult::reference_changed_count() const {
    return std::accumulate(reference_change.begin(), reference_change.end(), std::size_t{0});
}

}  // namespace mapdiff
