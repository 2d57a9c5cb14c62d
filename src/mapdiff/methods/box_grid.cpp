#include "mapdiff/methods/box_grid.hpp"

#include <algorithm>
#include <cmath>

#include "mapdiff/methods/change_map.hpp"

namespace mapdiff::change_map {

BoxGrid::Range BoxGrid::cells_of(const Box& box) const {
    const Eigen::Vector3d lo = (box.min * inv_cell_).array().floor();
    const Eigen::Vector3d hi = (box.max * inv_cell_).array().floor();
    Range r;
    // Keys must stay in int32, and a box over many cells is cheaper on the large list.
    constexpr double kLimit = 1 << 30;
    if (!(lo.array().abs() < kLimit).all() || !(hi.array().abs() < kLimit).all()) return r;
    const Eigen::Vector3d count = (hi - lo).array() + 1.0;
    if (count.prod() > kMaxCells) return r;
    auto key = [](const Eigen::Vector3d& v) {
        return VoxelKey{static_cast<std::int32_t>(v.x()), static_cast<std::int32_t>(v.y()),
                        static_cast<std::int32_t>(v.z())};
    };
    r.lo = key(lo);
    r.hi = key(hi);
    r.small = true;
    return r;
}

void BoxGrid::insert(std::uint32_t id, const Box& box) {
    if (id >= met_.size()) met_.resize(id + 1, 0);
    const Range r = cells_of(box);
    if (!r.small) {
        large_.push_back(id);
        std::inplace_merge(large_.begin(), large_.end() - 1, large_.end());
        return;
    }
    for (std::int32_t x = r.lo.x; x <= r.hi.x; ++x)
        for (std::int32_t y = r.lo.y; y <= r.hi.y; ++y)
            for (std::int32_t z = r.lo.z; z <= r.hi.z; ++z) {
                std::uint32_t& head = heads_[VoxelKey{x, y, z}];
                entries_.push_back({id, head});
                head = static_cast<std::uint32_t>(entries_.size());
            }
}

void BoxGrid::query(const Box& box, std::vector<std::uint32_t>& out) {
    out.clear();
    if (++queries_ == 0) {  // the marks wrapped around: start again
        std::fill(met_.begin(), met_.end(), 0);
        queries_ = 1;
    }
    auto list = [&](std::uint32_t head) {
        for (std::uint32_t e = head; e != 0; e = entries_[e - 1].next) {
            const std::uint32_t id = entries_[e - 1].id;
            if (met_[id] == queries_) continue;
            met_[id] = queries_;
            out.push_back(id);
        }
    };
    const Range r = cells_of(box);
    if (r.small) {
        for (std::int32_t x = r.lo.x; x <= r.hi.x; ++x)
            for (std::int32_t y = r.lo.y; y <= r.hi.y; ++y)
                for (std::int32_t z = r.lo.z; z <= r.hi.z; ++z)
                    if (const std::uint32_t* head = heads_.find(VoxelKey{x, y, z})) list(*head);
    } else {
        // A query over many cells: every box is a candidate (the caller tests each).
        for (const std::uint32_t head : heads_.cells()) list(head);
    }
    const auto listed = static_cast<std::ptrdiff_t>(out.size());
    std::sort(out.begin(), out.end());
    out.insert(out.end(), large_.begin(), large_.end());
    std::inplace_merge(out.begin(), out.begin() + listed, out.end());
}

void BoxGrid::clear() {
    heads_ = VoxelMap<std::uint32_t>(1.0 / inv_cell_);
    entries_.clear();
    large_.clear();
    std::fill(met_.begin(), met_.end(), 0);
    queries_ = 0;
}

}  // namespace mapdiff::change_map
