#include "mapdiff/core/kdtree.hpp"

#include <tbb/parallel_invoke.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>

#include "mapdiff/core/parallel.hpp"
#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff {

// A balanced tree of median splits over a copy of the finite points, kept in tree order. A node's
// range follows from its position (each split halves its range), so inner nodes hold only their
// split plane, and each leaf's points are contiguous: scanning a leaf touches a few cache lines
// instead of missing once per point through an index into the caller's array. Each leaf keeps its
// bounding box, which rejects most leaves near a query without reading their points.
struct KdTree::Impl {
    struct Entry {
        Eigen::Vector3f p;
        std::uint32_t id;  // index in the caller's span
    };
    // Leaf size for the SIMD-friendly scan: distances of one leaf go to a stack buffer.
    static constexpr std::size_t kMaxLeaf = 64;
    struct Split {
        float value;
        int dim;
    };
    struct Box {
        Eigen::Vector3f lo, hi;
    };
    std::vector<Entry> entries;      // tree order, while building
    std::vector<float> x, y, z;      // tree order, one array per axis so that leaf scans vectorise
    std::vector<std::uint32_t> ids;  // input index of each point, tree order
    std::vector<Split> splits;       // inner nodes in heap order: the children of n are 2n+1, 2n+2
    std::vector<Box> leaves;         // tight box of leaf l, node splits.size() + l
    std::vector<Box> cells;          // of every node: the region its split planes bound
    Box root;                        // of all points
    int depth = 0;                   // of the leaves; the root is at depth 0
    bool parallel = true;            // build large subtrees' halves in parallel

    void build(std::size_t node, std::size_t begin, std::size_t end, int level, const Box& cell);

    // Calls visit(begin, end) for the points of every leaf whose box is closer than `bound`,
    // nearest side first. `bound` is a squared distance the visitor may shrink as it finds points.
    // `cell_sq` is the squared distance from q to the node's cell, `offset` its per-axis parts
    // (as in Arya and Mount's incremental distance): a far child is entered only when its cell,
    // not merely its splitting plane, is closer than the bound.
    template <class Visit>
    void descend(const Eigen::Vector3f& q,
                 std::size_t node,
                 std::size_t begin,
                 std::size_t end,
                 int level,
                 float cell_sq,
                 Eigen::Vector3f& offset,
                 const float& bound,
                 Visit& visit) const {
        if (level == depth) {
            if (gap(leaves[node - splits.size()], q).squaredNorm() < bound) visit(begin, end);
            return;
        }
        const Split s = splits[node];
        const std::size_t mid = begin + (end - begin) / 2;
        const float diff = q[s.dim] - s.value;
        const std::size_t near = diff < 0 ? 2 * node + 1 : 2 * node + 2;
        const bool near_is_left = diff < 0;
        descend(q, near, near_is_left ? begin : mid, near_is_left ? mid : end, level + 1, cell_sq,
                offset, bound, visit);
        const float saved = offset[s.dim];
        const float far_sq = cell_sq - saved * saved + diff * diff;
        if (far_sq < bound) {
            offset[s.dim] = diff;
            descend(q, near_is_left ? 2 * node + 2 : 2 * node + 1, near_is_left ? mid : begin,
                    near_is_left ? end : mid, level + 1, far_sq, offset, bound, visit);
            offset[s.dim] = saved;
        }
    }

    // Calls f(input index, squared distance) for the points in [begin, end).
    template <class F>
    void for_each_point(const Eigen::Vector3f& q, std::size_t begin, std::size_t end, F&& f) const {
        for (std::size_t i = begin; i < end; ++i) {
            const float dx = x[i] - q.x(), dy = y[i] - q.y(), dz = z[i] - q.z();
            f(ids[i], dx * dx + dy * dy + dz * dz);
        }
    }

    // Per-axis distance from q to the box (0 inside it).
    static Eigen::Vector3f gap(const Box& box, const Eigen::Vector3f& q) {
        return (box.lo - q).cwiseMax(q - box.hi).cwiseMax(0.0f);
    }

    // True when the ball of squared radius r2 around q lies inside the box: then no point
    // outside the box's subtree can be closer than the ball's radius. Points of other subtrees
    // may lie on the box's faces, but never strictly closer.
    static bool ball_inside(const Box& box, const Eigen::Vector3f& q, float r2) {
        const Eigen::Vector3f below = q - box.lo, above = box.hi - q;
        return (below.array() > 0).all() && (above.array() > 0).all() &&
               below.cwiseProduct(below).minCoeff() >= r2 &&
               above.cwiseProduct(above).minCoeff() >= r2;
    }

    std::int64_t nearest(const Eigen::Vector3f& q, float& best, std::int64_t hint) const;

    template <class Visit>
    void search(const Eigen::Vector3f& q, const float& bound, Visit&& visit) const {
        Eigen::Vector3f offset = Eigen::Vector3f::Zero();
        descend(q, 0, 0, ids.size(), 0, 0.0f, offset, bound, visit);
    }
};

namespace {

// Subtrees at least this large build their two halves in parallel.
constexpr std::size_t kParallelBuild = std::size_t{1} << 14;

}  // namespace

void KdTree::Impl::build(
    std::size_t node, std::size_t begin, std::size_t end, int level, const Box& cell) {
    cells[node] = cell;
    Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
    Eigen::Vector3f hi = -lo;
    for (std::size_t i = begin; i < end; ++i) {
        lo = lo.cwiseMin(entries[i].p);
        hi = hi.cwiseMax(entries[i].p);
    }
    if (node == 0) root = {lo, hi};
    if (level == depth) {
        leaves[node - splits.size()] = {lo, hi};
        return;
    }
    int dim = 0;
    (hi - lo).maxCoeff(&dim);  // split the widest side
    const std::size_t mid = begin + (end - begin) / 2;
    const auto first = entries.begin() + static_cast<std::ptrdiff_t>(begin);
    std::nth_element(first, entries.begin() + static_cast<std::ptrdiff_t>(mid),
                     entries.begin() + static_cast<std::ptrdiff_t>(end),
                     [dim](const Entry& a, const Entry& b) { return a.p[dim] < b.p[dim]; });
    // Left of mid <= value <= right of mid, so a query may skip a side farther than the plane.
    splits[node] = {entries[mid].p[dim], dim};
    Box left_cell = cell, right_cell = cell;
    left_cell.hi[dim] = right_cell.lo[dim] = splits[node].value;
    auto left = [&] { build(2 * node + 1, begin, mid, level + 1, left_cell); };
    auto right = [&] { build(2 * node + 2, mid, end, level + 1, right_cell); };
    if (parallel && end - begin >= kParallelBuild) {
        tbb::parallel_invoke(left, right);
    } else {
        left();
        right();
    }
}

KdTree::KdTree(std::span<const Eigen::Vector3f> points, int leaf_size, int threads)
    : impl_(std::make_unique<Impl>()) {
    auto& t = *impl_;
    t.entries.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        if (is_finite(points[i])) t.entries.push_back({points[i], static_cast<std::uint32_t>(i)});
    if (t.entries.empty()) return;
    // The shallowest depth whose leaves hold at most leaf_size points.
    const auto leaf = static_cast<std::size_t>(std::clamp<int>(leaf_size, 1, Impl::kMaxLeaf));
    while (((t.entries.size() - 1) >> t.depth) + 1 > leaf) ++t.depth;
    t.splits.resize((std::size_t{1} << t.depth) - 1);
    t.leaves.resize(std::size_t{1} << t.depth);
    t.parallel = threads != 1;
    tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
    t.cells.resize(t.splits.size() + t.leaves.size());
    const Eigen::Vector3f inf = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
    arena.execute([&] { t.build(0, 0, t.entries.size(), 0, {-inf, inf}); });
    const std::size_t n = t.entries.size();
    t.x.resize(n), t.y.resize(n), t.z.resize(n), t.ids.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
        const Impl::Entry& e = t.entries[i];
        t.x[i] = e.p.x(), t.y[i] = e.p.y(), t.z[i] = e.p.z(), t.ids[i] = e.id;
    }
    t.entries = {};  // only needed while building
}

KdTree::~KdTree() = default;
KdTree::KdTree(KdTree&&) noexcept = default;
KdTree& KdTree::operator=(KdTree&&) noexcept = default;

std::size_t KdTree::size() const {
    return impl_->ids.size();
}

// The nearest point to q closer than sqrt(best), starting from tree position `hint` (any point:
// a close one lets the search prune nearly everything off its path). Returns the tree position,
// or -1, and leaves the squared distance in `best`.
std::int64_t KdTree::Impl::nearest(const Eigen::Vector3f& q, float& best, std::int64_t hint) const {
    std::int64_t found = -1;
    auto scan = [&](std::size_t begin, std::size_t end) {
        float d[kMaxLeaf];
        const std::size_t n = end - begin;
        const float *px = &x[begin], *py = &y[begin], *pz = &z[begin];
        for (std::size_t i = 0; i < n; ++i) {  // no branches: the compiler vectorises this
            const float dx = px[i] - q.x(), dy = py[i] - q.y(), dz = pz[i] - q.z();
            d[i] = dx * dx + dy * dy + dz * dz;
        }
        for (std::size_t i = 0; i < n; ++i)
            if (d[i] < best) best = d[i], found = static_cast<std::int64_t>(begin + i);
    };
    if (hint < 0) {
        search(q, best, scan);
        return found;
    }
    // Bottom-up from the hint's leaf: search it, then each ancestor's other child while the ball
    // of the best distance so far still leaves the ancestor's cell. A close hint ends the walk
    // after a level or two instead of a descent from the root.
    std::size_t node = 0, begin = 0, end = ids.size();
    std::size_t path_begin[64], path_end[64];
    const auto h = static_cast<std::size_t>(hint);
    for (int level = 0; level < depth; ++level) {
        path_begin[level] = begin, path_end[level] = end;
        const std::size_t mid = begin + (end - begin) / 2;
        if (h < mid) {
            node = 2 * node + 1, end = mid;
        } else {
            node = 2 * node + 2, begin = mid;
        }
    }
    scan(begin, end);
    for (int level = depth; level > 0 && !ball_inside(cells[node], q, best); --level) {
        const std::size_t parent = (node - 1) / 2, pb = path_begin[level - 1],
                          pe = path_end[level - 1], mid = pb + (pe - pb) / 2;
        const bool is_left = node == 2 * parent + 1;
        const std::size_t sibling = is_left ? node + 1 : node - 1;
        Eigen::Vector3f offset = gap(cells[sibling], q);
        const float cell_sq = offset.squaredNorm();
        if (cell_sq < best)
            descend(q, sibling, is_left ? mid : pb, is_left ? pe : mid, level, cell_sq, offset,
                    best, scan);
        node = parent;
    }
    return found;
}

Neighbor KdTree::nearest(const Eigen::Vector3f& query, float max_distance) const {
    if (size() == 0) return {};
    // Starting from a finite radius prunes most of the tree when the answer is "nothing near".
    float best = std::isinf(max_distance) ? std::numeric_limits<float>::infinity()
                                          : max_distance * max_distance;
    const std::int64_t at = impl_->nearest(query, best, -1);
    if (at < 0) return {};
    return {impl_->ids[static_cast<std::size_t>(at)], best};
}

namespace {

// Spreads the low 10 bits of v to every third bit (for a 30-bit Morton code).
std::uint32_t spread_bits(std::uint32_t v) {
    v &= 0x3ff;
    v = (v | (v << 16)) & 0x30000ff;
    v = (v | (v << 8)) & 0x300f00f;
    v = (v | (v << 4)) & 0x30c30c3;
    v = (v | (v << 2)) & 0x9249249;
    return v;
}

// Indices of `points` in Morton (Z-curve) order over the box [lo, hi], by a three-pass radix sort
// of 30-bit codes: O(n), and consecutive queries then land in the same leaves.
std::vector<std::uint32_t> morton_order(std::span<const Eigen::Vector3f> points,
                                        const Eigen::Vector3f& lo,
                                        const Eigen::Vector3f& hi) {
    const Eigen::Vector3f scale = 1023.0f / (hi - lo).cwiseMax(1e-6f).array();
    std::vector<std::uint32_t> code(points.size()), order(points.size()), next(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
        // NaN and far-off queries clamp to the box's faces; order only affects speed.
        const Eigen::Vector3f c =
            ((points[i] - lo).cwiseProduct(scale)).cwiseMax(0.0f).cwiseMin(1023.0f);
        const auto cell = [&](int k) {
            return std::isnan(c[k]) ? 0u : static_cast<std::uint32_t>(c[k]);
        };
        code[i] = spread_bits(cell(0)) | spread_bits(cell(1)) << 1 | spread_bits(cell(2)) << 2;
        order[i] = static_cast<std::uint32_t>(i);
    }
    for (int shift = 0; shift < 30; shift += 10) {
        std::vector<std::uint32_t> count(1025, 0);
        for (std::uint32_t i : order) ++count[((code[i] >> shift) & 0x3ff) + 1];
        for (std::size_t b = 1; b < count.size(); ++b) count[b] += count[b - 1];
        for (std::uint32_t i : order) next[count[(code[i] >> shift) & 0x3ff]++] = i;
        order.swap(next);
    }
    return order;
}

}  // namespace

void KdTree::nearest_all(std::span<const Eigen::Vector3f> queries,
                         float max_distance,
                         std::span<Neighbor> out,
                         int threads) const {
    const Impl& t = *impl_;
    if (size() == 0) {
        std::fill(out.begin(), out.end(), Neighbor{});
        return;
    }
    const float limit = std::isinf(max_distance) ? std::numeric_limits<float>::infinity()
                                                 : max_distance * max_distance;
    const Impl::Box& root = t.root;
    const std::vector<std::uint32_t> order = morton_order(queries, root.lo, root.hi);
    parallel_for_chunks(order.size(), threads, [&](std::size_t begin, std::size_t end) {
        std::int64_t hint = -1;  // the previous query's answer: close, in Morton order
        for (std::size_t k = begin; k < end; ++k) {
            const std::uint32_t i = order[k];
            if (!is_finite(queries[i])) {
                out[i] = {};
                continue;
            }
            float best = limit;
            const std::int64_t at = t.nearest(queries[i], best, hint);
            if (at < 0) {
                out[i] = {};
                continue;
            }
            hint = at;
            out[i] = {t.ids[static_cast<std::size_t>(at)], best};
        }
    });
}

void KdTree::knn(const Eigen::Vector3f& query, std::size_t k, std::vector<Neighbor>& out) const {
    out.clear();
    if (size() == 0 || k == 0) return;
    k = std::min(k, size());
    // `out` stays sorted; the bound is the k-th distance once k points are in.
    float bound = std::numeric_limits<float>::infinity();
    impl_->search(query, bound, [&](std::size_t begin, std::size_t end) {
        impl_->for_each_point(query, begin, end, [&](std::uint32_t id, float d) {
            if (d >= bound) return;
            const Neighbor n{id, d};
            const auto at = std::upper_bound(out.begin(), out.end(), n,
                                             [](const auto& a, const auto& b) {
                                                 return a.distance_sq < b.distance_sq;
                                             }) -
                            out.begin();
            if (out.size() == k) out.pop_back();  // d < bound: the new point goes before the last
            out.insert(out.begin() + at, n);
            if (out.size() == k) bound = out.back().distance_sq;
        });
    });
}

void KdTree::radius(const Eigen::Vector3f& query, float radius, std::vector<Neighbor>& out) const {
    out.clear();
    if (size() == 0) return;
    const float r2 = radius * radius;
    impl_->search(query, r2, [&](std::size_t begin, std::size_t end) {
        impl_->for_each_point(query, begin, end, [&](std::uint32_t id, float d) {
            if (d < r2) out.push_back({id, d});
        });
    });
    std::sort(out.begin(), out.end(),
              [](const auto& a, const auto& b) { return a.distance_sq < b.distance_sq; });
}

}  // namespace mapdiff
