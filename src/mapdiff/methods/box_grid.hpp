#pragma once
// A hash grid over axis-aligned boxes for change mapping (change_map.hpp; ours, for long
// sorties): each box is listed in every cubic cell it touches, so the boxes that may overlap a
// query box are those listed in its cells, and a new cluster is compared with the clusters
// around it instead of every cluster of the sortie. Two boxes that overlap with a volume share
// an interior point, and that point's cell is in both boxes' cell ranges, so no overlap is
// missed. A box over more than kMaxCells cells (a wall, a box with a coordinate beyond 2^30
// cells) is kept on a short list that every query returns instead of in thousands of cells.
// The lists are linked through one array (no heap allocation per cell), as core/voxel.hpp's
// flat cells.

#include <cstdint>
#include <vector>

#include "mapdiff/core/voxel.hpp"

namespace mapdiff::change_map {

struct Box;

class BoxGrid {
  public:
    static constexpr double kMaxCells = 512;

    // 2 m: about the size of a change cluster (0.3 to 2 m objects), so a box lists in 1 to 8
    // cells. In bench_change_map's patrol after 10k scans (load 9) 1 m cells took 1.6 ms a
    // scan, 2 m and 4 m 1.1 ms.
    explicit BoxGrid(double cell_m = 2.0) : heads_(cell_m), inv_cell_(1.0 / cell_m) {}

    // Box ids are the callers' (change_map: the cluster's index); 2^32 clusters would take a
    // terabyte of cluster records first.
    void insert(std::uint32_t id, const Box& box);
    // The ids of every inserted box whose cells meet `box`'s, ascending, each once (a
    // superset of the boxes that overlap it). `out` is reused. Not const: it marks the ids it
    // has met, so a box listed in several cells is sorted once.
    void query(const Box& box, std::vector<std::uint32_t>& out);
    // Forgets every box (change_map re-inserts the clusters it keeps after retiring some).
    void clear();
    std::size_t entries() const { return entries_.size() + large_.size(); }

  private:
    struct Entry {
        std::uint32_t id = 0;
        std::uint32_t next = 0;  // 1 + index of the next entry of the cell, 0: the last
    };
    struct Range {
        VoxelKey lo, hi;
        bool small = false;  // fits kMaxCells cells
    };
    Range cells_of(const Box& box) const;

    VoxelMap<std::uint32_t> heads_;  // per cell: 1 + index of its newest entry
    double inv_cell_;
    std::vector<Entry> entries_;
    std::vector<std::uint32_t> large_;  // ascending
    std::vector<std::uint32_t> met_;    // per id: the last query that met it
    std::uint32_t queries_ = 0;
};

}  // namespace mapdiff::change_map
