#pragma once
// Voxel traversal of a segment (Amanatides & Woo 1987, "A fast voxel traversal algorithm for ray
// tracing"): the voxels of side `voxel_size` that the segment a -> b passes through, in order,
// a's voxel first and b's voxel last. Header-only so the visitor inlines into the loop.
//
// Each step moves to the face neighbour whose boundary the segment reaches first (the smallest
// t_max). The number of steps is fixed in advance, |kb - ka| summed over the axes, and only axes
// that still have steps left may be chosen (an exhausted axis's t_max becomes infinite), so
// rounding can never overshoot b's voxel or loop: the walk always ends exactly in b's voxel.
//
// traverse_segment_blocks is the same walk that crosses whole blocks of 2^bits voxels a side
// without visiting their voxels when the caller says it does not need them (free or unobserved
// space), and visits exactly the voxels traverse_segment visits in the other blocks. Why that
// is exact, float rounding included: axis i's m-th boundary crossing (m = 0, 1, ...) is at
// t_first_i + m * t_delta_i in float, a closed form rather than a running sum, so it is
// non-decreasing in m (float products and sums round monotonically) and any one of them costs
// one multiply-add. Each step takes the smallest head of the three sequences, ties to the higher
// axis (see next_axis): a merge of sorted lists, so the steps come in the sorted order of
// (t, -axis) over all crossings, and the steps before the one that leaves a block are, on every
// axis, its crossings that sort before that one. The exit crossing is the earliest of the
// axes' last crossings in the block, and each axis's count before it is one estimate from the
// closed form, checked and corrected against the same closed form: a few multiply-adds a block,
// whatever its size. (A running sum t += t_delta, Amanatides & Woo's own, needs a sum per voxel
// crossed to give the same t; the closed form is also nearer the exact t.)

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>

#include "mapdiff/core/voxel.hpp"

namespace mapdiff::occupancy {

// The walk's state: the current voxel, and per axis the direction, the steps taken and left, and
// the t of the next boundary crossing (infinite once no steps are left).
struct SegmentWalk {
    std::int32_t key[3];
    std::int32_t step[3], left[3], taken[3] = {0, 0, 0};
    // Axis i's m-th crossing is at t_at(i, m); per_t[i] = |b - a|_i in voxels = 1 / t_delta[i].
    float t_first[3], t_delta[3], per_t[3], t_max[3];
    // Every axis with steps left has finite t_first and t_delta: false only for segments so
    // short in one axis (about 1e-38 voxels) that t_delta overflows; such walks are stepped one
    // voxel at a time.
    bool finite = true;

    SegmentWalk(const Eigen::Vector3f& a, const Eigen::Vector3f& b, float inv_voxel_size) {
        const Eigen::Vector3f pa = a * inv_voxel_size, pb = b * inv_voxel_size;  // voxel units
        key[0] = floor_to_int(pa.x());
        key[1] = floor_to_int(pa.y());
        key[2] = floor_to_int(pa.z());
        const std::int32_t end[3] = {floor_to_int(pb.x()), floor_to_int(pb.y()),
                                     floor_to_int(pb.z())};
        for (int i = 0; i < 3; ++i) {
            const float d = pb[i] - pa[i];
            left[i] = std::abs(end[i] - key[i]);
            step[i] = end[i] > key[i] ? 1 : -1;
            per_t[i] = std::abs(d);
            if (left[i] == 0 || d == 0.0f) {
                t_first[i] = t_delta[i] = t_max[i] = kInfinity;
                continue;
            }
            const float boundary = static_cast<float>(key[i] + (step[i] > 0 ? 1 : 0));
            t_first[i] = t_max[i] = (boundary - pa[i]) / d;
            t_delta[i] = static_cast<float>(step[i]) / d;
            finite = finite && std::isfinite(t_first[i]) && std::isfinite(t_delta[i]);
        }
    }

    std::int32_t steps_left() const { return left[0] + left[1] + left[2]; }
    VoxelKey voxel() const { return {key[0], key[1], key[2]}; }

    // The t of axis i's m-th boundary crossing. One rounding with FMA, two without; the same
    // either way wherever the header is compiled, so every walk agrees.
    float t_at(int i, std::int32_t m) const {
#ifdef __FMA__
        return std::fma(static_cast<float>(m), t_delta[i], t_first[i]);
#else
        return t_first[i] + static_cast<float>(m) * t_delta[i];
#endif
    }

    // The axis whose next boundary comes first; ties go to the higher axis; an axis with no
    // steps left has t_max = inf.
    int next_axis() const {
        return t_max[0] < t_max[1] ? (t_max[0] < t_max[2] ? 0 : 2) : (t_max[1] < t_max[2] ? 1 : 2);
    }
    // One step (steps_left() > 0); returns the axis moved along.
    int advance() {
        const int axis = next_axis();
        key[axis] += step[axis];
        ++taken[axis];
        t_max[axis] = --left[axis] > 0 ? t_at(axis, taken[axis]) : kInfinity;
        return axis;
    }

    // Steps, none visited, until the walk leaves the block of 2^bits voxels it is in; false when
    // the segment ends inside it first (the walk is then left at an arbitrary voxel of it).
    template <int Bits>
    bool cross_block() {
        constexpr std::int32_t kSide = 1 << Bits;
        std::int32_t n[3];
        for (int i = 0; i < 3; ++i) {
            const std::int32_t local = key[i] & (kSide - 1);
            n[i] = step[i] > 0 ? kSide - local : local + 1;
        }
        const Crossing c = finite ? cross_out(n) : Crossing::Unsure;
        if (c == Crossing::Unsure) return step_out_of_block<Bits>();
        return c == Crossing::Left;
    }

    // cross_block for any box of voxels [lo, hi] (inclusive keys) that holds the current voxel,
    // e.g. a run of free cells: the same state as the plain walk's on leaving it.
    bool cross_box(const std::int32_t lo[3], const std::int32_t hi[3]) {
        std::int32_t n[3];
        for (int i = 0; i < 3; ++i) n[i] = step[i] > 0 ? hi[i] - key[i] + 1 : key[i] - lo[i] + 1;
        const Crossing c = finite ? cross_out(n) : Crossing::Unsure;
        if (c == Crossing::Unsure) return step_out_of_box(lo, hi);
        return c == Crossing::Left;
    }

  private:
    static constexpr float kInfinity = std::numeric_limits<float>::infinity();

    enum class Crossing { Left, Ended, Unsure };

    // The walk out of a box, n[i] steps along axis i away (n[i] >= 1). Ended: b lies inside the
    // box (the walk is left unchanged). Unsure: a t overflowed; nothing changed.
    Crossing cross_out(const std::int32_t n[3]) {
        float exit[3];
        for (int i = 0; i < 3; ++i)  // axis i's last crossing in the box, if the segment has it
            exit[i] = left[i] >= n[i] ? t_at(i, taken[i] + n[i] - 1) : kInfinity;
        const int e = exit[0] < exit[1] ? (exit[0] < exit[2] ? 0 : 2) : (exit[1] < exit[2] ? 1 : 2);
        if (!(exit[e] < kInfinity)) {
            const bool exits = left[0] >= n[0] || left[1] >= n[1] || left[2] >= n[2];
            return exits ? Crossing::Unsure : Crossing::Ended;
        }
        switch (e) {  // the exit axis as a constant, so the per-axis state stays in registers
            case 0:
                return cross_out_by<0>(n, exit[0]);
            case 1:
                return cross_out_by<1>(n, exit[1]);
            default:
                return cross_out_by<2>(n, exit[2]);
        }
    }

    // cross_out once axis E's exit crossing, at t = x, is known to come first.
    template <int E>
    Crossing cross_out_by(const std::int32_t n[3], float x) {
        constexpr int kA = E == 0 ? 1 : 0, kB = E == 2 ? 1 : 2;
        // The other axes' crossings that sort before it: t smaller, or equal and axis > E.
        const std::int32_t ca = crossings_before(kA, std::min(n[kA], left[kA]), x, kA > E);
        const std::int32_t cb = crossings_before(kB, std::min(n[kB], left[kB]), x, kB > E);
        if (ca == n[kA] || cb == n[kB]) return Crossing::Unsure;  // cannot be: E is first
        steps_along(E, n[E]);
        steps_along(kA, ca);
        steps_along(kB, cb);
        return Crossing::Left;
    }

    void steps_along(int i, std::int32_t count) {
        if (count == 0) return;
        key[i] += count * step[i];
        left[i] -= count;
        taken[i] += count;
        t_max[i] = left[i] == 0 ? kInfinity : t_at(i, taken[i]);
    }

    // How many of axis i's next `avail` crossings come before t = x (at x too when `ties`): an
    // estimate from the closed form, corrected by it (it is non-decreasing, so a prefix counts).
    std::int32_t crossings_before(int i, std::int32_t avail, float x, bool ties) const {
        if (avail == 0) return 0;
        auto before = [&](std::int32_t m) {
            const float t = t_at(i, taken[i] + m);
            return ties ? t <= x : t < x;
        };
        // The crossings before x are those with m < guess, so about ceil(guess) of them.
        const float guess = (x - t_first[i]) * per_t[i] - static_cast<float>(taken[i]);
        std::int32_t c = !(guess > 0) ? 0
                         : guess >= static_cast<float>(avail)
                             ? avail
                             : static_cast<std::int32_t>(guess) + 1;
        while (c > 0 && !before(c - 1)) --c;
        while (c < avail && before(c)) ++c;
        return c;
    }

    bool step_out_of_box(const std::int32_t lo[3], const std::int32_t hi[3]) {
        while (steps_left() > 0) {
            const int axis = advance();
            if (key[axis] < lo[axis] || key[axis] > hi[axis]) return true;
        }
        return false;
    }

    template <int Bits>
    bool step_out_of_block() {
        const std::int32_t block[3] = {key[0] >> Bits, key[1] >> Bits, key[2] >> Bits};
        while (steps_left() > 0) {
            const int axis = advance();
            if ((key[axis] >> Bits) != block[axis]) return true;
        }
        return false;
    }
};

// visit(const VoxelKey&) -> bool: false stops the walk. Returns the number of voxels visited.
template <class Visit>
std::uint32_t traverse_segment(const Eigen::Vector3f& a,
                               const Eigen::Vector3f& b,
                               float inv_voxel_size,
                               Visit&& visit) {
    SegmentWalk w(a, b, inv_voxel_size);
    std::uint32_t visited = 1;
    if (!visit(w.voxel())) return visited;
    std::int32_t steps = w.steps_left();
    while (steps-- > 0) {
        w.advance();
        ++visited;
        if (!visit(w.voxel())) return visited;
    }
    return visited;
}

// One block of the block walks below: the block w is in, crossed unseen when need(block_key) is
// false, else its voxels visited in order until the walk leaves it (only the axis stepped along
// can). Returns the walk's count when it ended in this block (stopped by visit, or at b), 0 when
// it goes on into the next block (a count is at least 1).
template <int Bits, class Need, class Visit>
std::uint32_t walk_block(SegmentWalk& w, std::uint32_t total, Need& need, Visit& visit) {
    const std::int32_t block[3] = {w.key[0] >> Bits, w.key[1] >> Bits, w.key[2] >> Bits};
    if (!need(VoxelKey{block[0], block[1], block[2]}))
        return w.template cross_block<Bits>() ? 0 : total;
    while (true) {
        if (!visit(w.voxel())) return total - static_cast<std::uint32_t>(w.steps_left());
        if (w.steps_left() == 0) return total;
        const int axis = w.advance();
        if ((w.key[axis] >> Bits) != block[axis]) return 0;
    }
}

// The walk of traverse_segment over blocks of 2^Bits voxels a side. need(block_key) -> bool is
// asked once per block the segment enters (block_key = voxel key >> Bits): true visits that
// block's voxels as traverse_segment does, in order (visit(const VoxelKey&) -> bool, false
// stops the walk), false crosses it unseen. Returns the voxels the walk passes through, visited
// or not, up to where it stopped: traverse_segment's count.
template <int Bits, class Need, class Visit>
std::uint32_t traverse_segment_blocks(const Eigen::Vector3f& a,
                                      const Eigen::Vector3f& b,
                                      float inv_voxel_size,
                                      Need&& need,
                                      Visit&& visit) {
    SegmentWalk w(a, b, inv_voxel_size);
    const auto total = static_cast<std::uint32_t>(w.steps_left()) + 1;
    while (true)
        if (const std::uint32_t done = walk_block<Bits>(w, total, need, visit)) return done;
}

// walk_block where a free block may stand for a box of free blocks: free_block(block_key, lo,
// hi) -> bool, true with [lo, hi] (block keys, inclusive) a box of blocks that holds it and
// that the walk needs none of (crossed in one step, cross_box); false visits the block.
template <int Bits, class FreeBlock, class Visit>
std::uint32_t walk_block_box(SegmentWalk& w,
                             std::uint32_t total,
                             FreeBlock& free_block,
                             Visit& visit) {
    const std::int32_t block[3] = {w.key[0] >> Bits, w.key[1] >> Bits, w.key[2] >> Bits};
    VoxelKey lo{block[0], block[1], block[2]}, hi = lo;
    if (free_block(lo, lo, hi)) {
        const std::int32_t vlo[3] = {lo.x << Bits, lo.y << Bits, lo.z << Bits};
        const std::int32_t vhi[3] = {((hi.x + 1) << Bits) - 1, ((hi.y + 1) << Bits) - 1,
                                     ((hi.z + 1) << Bits) - 1};
        return w.cross_box(vlo, vhi) ? 0 : total;
    }
    while (true) {
        if (!visit(w.voxel())) return total - static_cast<std::uint32_t>(w.steps_left());
        if (w.steps_left() == 0) return total;
        const int axis = w.advance();
        if ((w.key[axis] >> Bits) != block[axis]) return 0;
    }
}

// traverse_segment_blocks with a second, coarser level, over free boxes: cells of 2^CoarseBits
// voxels a side (CoarseBits > Bits), each made of blocks of 2^Bits. free_cell(cell_key, lo,
// hi) -> bool is asked once per cell (voxel key >> CoarseBits) the segment enters, true meaning
// the cell is free and
// [lo, hi] (cell keys, inclusive) a box of free cells that holds it, crossed in one step as its
// cells would have been one by one (cross_box); false walks the cell block by block, where
// free_block(block_key, lo, hi) does the same for blocks (walk_block_box) and visit(key) sees
// the voxels of the others. The voxels visited and the count are traverse_segment's.
template <int Bits, int CoarseBits, class FreeCell, class FreeBlock, class Visit>
std::uint32_t traverse_segment_boxes(const Eigen::Vector3f& a,
                                     const Eigen::Vector3f& b,
                                     float inv_voxel_size,
                                     FreeCell&& free_cell,
                                     FreeBlock&& free_block,
                                     Visit&& visit) {
    static_assert(CoarseBits > Bits);
    SegmentWalk w(a, b, inv_voxel_size);
    const auto total = static_cast<std::uint32_t>(w.steps_left()) + 1;
    auto cell_of = [&] {
        return VoxelKey{w.key[0] >> CoarseBits, w.key[1] >> CoarseBits, w.key[2] >> CoarseBits};
    };
    while (true) {
        const VoxelKey cell = cell_of();
        VoxelKey lo = cell, hi = cell;
        if (free_cell(cell, lo, hi)) {
            const std::int32_t vlo[3] = {lo.x << CoarseBits, lo.y << CoarseBits,
                                         lo.z << CoarseBits};
            const std::int32_t vhi[3] = {((hi.x + 1) << CoarseBits) - 1,
                                         ((hi.y + 1) << CoarseBits) - 1,
                                         ((hi.z + 1) << CoarseBits) - 1};
            if (!w.cross_box(vlo, vhi)) return total;
            continue;
        }
        do {  // block by block until the walk leaves the cell
            if (const std::uint32_t done = walk_block_box<Bits>(w, total, free_block, visit))
                return done;
        } while (cell_of() == cell);
    }
}

}  // namespace mapdiff::occupancy
