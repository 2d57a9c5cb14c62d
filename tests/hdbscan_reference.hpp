#pragma once
// The clustering stage's k-NN and minimum spanning tree as they were before round 9 (branch
// hdb12, commit ef24eda), frozen here as the oracle for the faster code in hdbscan.cpp: with
// equal weights Boruvka may pick any of several lightest edges, and the new code must pick the
// very same ones, so that edges, their order, and with them labels and cluster ids stay
// bit-identical. Do not "fix" or speed up this file; it is the old behaviour by definition.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <span>
#include <vector>

#include "mapdiff/methods/hdbscan.hpp"

namespace hdbscan_reference {

using mapdiff::hdbscan::MstEdge;

inline constexpr double kInf = std::numeric_limits<double>::infinity();

// Squared distance in double from float coordinates; every stage uses this one formula, so equal
// distances compare equal everywhere.
inline double dist2(const Eigen::Vector3f& a, const Eigen::Vector3f& b) {
    const double dx = double(a.x()) - double(b.x());
    const double dy = double(a.y()) - double(b.y());
    const double dz = double(a.z()) - double(b.z());
    return dx * dx + dy * dy + dz * dz;
}

// A small kd-tree that, unlike core::KdTree, exposes its nodes: Boruvka needs per-node bounds
// (box, smallest core distance, single component) to prune. Median split on the widest axis,
// nodes in preorder so that children follow their parent.
class Tree {
  public:
    struct Node {
        Eigen::Vector3f lo, hi;
        std::uint32_t begin = 0, end = 0;  // range in order()
        std::int32_t left = -1, right = -1;
    };

    explicit Tree(std::span<const Eigen::Vector3f> points) {
        items_.resize(points.size());
        for (std::size_t i = 0; i < points.size(); ++i)
            items_[i] = {points[i], static_cast<std::uint32_t>(i)};
        if (!points.empty()) build(0, static_cast<std::uint32_t>(points.size()));
        order_.resize(points.size());
        sorted_.resize(points.size());
        for (std::size_t i = 0; i < items_.size(); ++i) {
            order_[i] = items_[i].index;
            sorted_[i] = items_[i].p;
        }
        items_ = {};
    }

    const std::vector<Node>& nodes() const { return nodes_; }
    const std::vector<std::uint32_t>& order() const { return order_; }
    const Eigen::Vector3f& sorted(std::size_t i) const { return sorted_[i]; }

    static double box_dist2(const Node& n, const Eigen::Vector3f& q) {
        double s = 0.0;
        for (int d = 0; d < 3; ++d) {
            double v = 0.0;
            if (q[d] < n.lo[d])
                v = double(n.lo[d]) - double(q[d]);
            else if (q[d] > n.hi[d])
                v = double(q[d]) - double(n.hi[d]);
            s += v * v;
        }
        return s;
    }

    // Squared distance to the k-th nearest point (the query point itself included when it is in
    // the tree), k >= 1 and k <= size. `best` is scratch, sorted ascending, size k.
    double kth_dist2(const Eigen::Vector3f& q, std::size_t k, std::vector<double>& best) const {
        best.assign(k, kInf);
        knn(0, q, best);
        return best.back();
    }

  private:
    static constexpr std::uint32_t kLeaf = 16;

    std::int32_t build(std::uint32_t begin, std::uint32_t end) {
        const auto id = static_cast<std::int32_t>(nodes_.size());
        nodes_.emplace_back();
        Node n;
        n.begin = begin;
        n.end = end;
        n.lo = n.hi = items_[begin].p;
        for (std::uint32_t i = begin + 1; i < end; ++i) {
            n.lo = n.lo.cwiseMin(items_[i].p);
            n.hi = n.hi.cwiseMax(items_[i].p);
        }
        if (end - begin > kLeaf) {
            int axis = 0;
            (n.hi - n.lo).maxCoeff(&axis);
            const std::uint32_t mid = begin + (end - begin) / 2;
            // Ties by index, so the tree (and with it every result) does not depend on the sort.
            std::nth_element(items_.begin() + begin, items_.begin() + mid, items_.begin() + end,
                             [axis](const Item& a, const Item& b) {
                                 const float va = a.p[axis], vb = b.p[axis];
                                 return va < vb || (va == vb && a.index < b.index);
                             });
            n.left = build(begin, mid);
            n.right = build(mid, end);
        }
        nodes_[static_cast<std::size_t>(id)] = n;
        return id;
    }

    void knn(std::int32_t id, const Eigen::Vector3f& q, std::vector<double>& best) const {
        const Node& n = nodes_[static_cast<std::size_t>(id)];
        if (box_dist2(n, q) >= best.back()) return;
        if (n.left < 0) {
            for (std::uint32_t i = n.begin; i < n.end; ++i) {
                const double d = dist2(q, sorted_[i]);
                if (d >= best.back()) continue;
                auto it = std::upper_bound(best.begin(), best.end(), d);
                std::copy_backward(it, best.end() - 1, best.end());
                *it = d;
            }
            return;
        }
        const Node& l = nodes_[static_cast<std::size_t>(n.left)];
        const Node& r = nodes_[static_cast<std::size_t>(n.right)];
        if (box_dist2(l, q) <= box_dist2(r, q)) {
            knn(n.left, q, best);
            knn(n.right, q, best);
        } else {
            knn(n.right, q, best);
            knn(n.left, q, best);
        }
    }

    struct Item {
        Eigen::Vector3f p;
        std::uint32_t index;
    };
    std::vector<Item> items_;  // only while building
    std::vector<std::uint32_t> order_;
    std::vector<Eigen::Vector3f> sorted_;
    std::vector<Node> nodes_;
};

struct UnionFind {
    std::vector<std::uint32_t> parent;
    explicit UnionFind(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
    std::uint32_t find(std::uint32_t x) {
        while (parent[x] != x) {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        return x;
    }
    // Keeps the smaller root, so component ids are deterministic.
    bool unite(std::uint32_t a, std::uint32_t b) {
        a = find(a);
        b = find(b);
        if (a == b) return false;
        if (b < a) std::swap(a, b);
        parent[b] = a;
        return true;
    }
};

// Boruvka over the kd-tree. Each round finds, for every component, a lightest mutual-reachability
// edge to another component, then merges along those edges. Correctness: a lightest edge leaving
// a component lies in some minimum spanning tree (cut property). With equal weights the choices
// may close a cycle; every edge on such a cycle has the same weight (each is lightest for its
// component and leaves its neighbour's too), so dropping the closing edge, as the union-find
// does, gives exactly the choices Boruvka makes under some tie-breaking order, and the result
// is a minimum spanning tree. Pruning per node: d_mreach(p, q) >= max(d_core(p), box distance,
// smallest d_core in the node), and nodes wholly inside p's component are skipped. The bound
// is shared by the whole component: only edges lighter than its best so far can matter. Across
// rounds components only merge, so p's lightest edge out only gets heavier: each point keeps a
// lower bound on it, and the edge itself while its far end stays in another component.
class Boruvka {
  public:
    Boruvka(const Tree& tree, std::span<const double> core)
        : tree_(tree), n_(tree.order().size()), uf_(tree.order().size()) {
        const auto& order = tree_.order();
        core2_.resize(n_);
        for (std::size_t i = 0; i < n_; ++i) core2_[i] = core[order[i]] * core[order[i]];
        const auto& nodes = tree_.nodes();
        node_core2_.assign(nodes.size(), kInf);
        node_comp_.assign(nodes.size(), -1);
        for (std::size_t k = nodes.size(); k-- > 0;) {
            const auto& nd = nodes[k];
            if (nd.left < 0) {
                for (std::uint32_t i = nd.begin; i < nd.end; ++i)
                    node_core2_[k] = std::min(node_core2_[k], core2_[i]);
            } else {
                node_core2_[k] = std::min(node_core2_[static_cast<std::size_t>(nd.left)],
                                          node_core2_[static_cast<std::size_t>(nd.right)]);
            }
        }
        comp_.resize(n_);
        lb_ = core2_;
        cand_.assign(n_, kNone);
    }

    // Works in tree positions (0..n-1 in order()); edges come back as input indices.
    std::vector<MstEdge> run() {
        std::vector<MstEdge> edges;
        if (n_ < 2) return edges;
        edges.reserve(n_ - 1);
        const auto& order = tree_.order();
        std::vector<double> best_w(n_);
        std::vector<std::uint32_t> best_a(n_), best_b(n_);
        while (edges.size() + 1 < n_) {
            for (std::uint32_t i = 0; i < n_; ++i) comp_[i] = uf_.find(i);
            label_nodes();
            std::fill(best_w.begin(), best_w.end(), kInf);
            // First the points whose lightest edge out is still known: cheap, and it gives
            // each component a bound that spares most searches below.
            for (std::uint32_t p = 0; p < n_; ++p) {
                if (cand_[p] == kNone) continue;
                const std::uint32_t c = comp_[p];
                if (comp_[cand_[p]] == c) {
                    cand_[p] = kNone;  // merged away; lb_[p] stays a lower bound
                } else if (lb_[p] < best_w[c]) {
                    best_w[c] = lb_[p];
                    best_a[c] = p;
                    best_b[c] = cand_[p];
                }
            }
            for (std::uint32_t p = 0; p < n_; ++p) {
                const std::uint32_t c = comp_[p];
                // Nothing from p can be lighter, or p's edge is already counted above.
                if (lb_[p] >= best_w[c] || cand_[p] != kNone) continue;
                p_ = p;
                pc_ = c;
                bound_ = best_w[c];
                found_ = kNone;
                search(0, lower_bound(0, tree_.sorted(p)));
                if (found_ != kNone) {
                    best_w[c] = lb_[p] = bound_;
                    best_a[c] = p;
                    best_b[c] = found_;
                    cand_[p] = found_;
                } else {
                    lb_[p] = std::max(lb_[p], best_w[c]);
                }
            }
            std::size_t added = 0;
            for (std::uint32_t c = 0; c < n_; ++c) {
                if (comp_[c] != c || best_w[c] == kInf) continue;
                if (!uf_.unite(best_a[c], best_b[c])) continue;
                edges.push_back({order[best_a[c]], order[best_b[c]], std::sqrt(best_w[c])});
                ++added;
            }
            if (added == 0) break;  // cannot happen on finite input; guards against a hang
        }
        return edges;
    }

  private:
    void label_nodes() {
        const auto& nodes = tree_.nodes();
        for (std::size_t k = nodes.size(); k-- > 0;) {
            const auto& nd = nodes[k];
            std::int64_t c;
            if (nd.left < 0) {
                c = comp_[nd.begin];
                for (std::uint32_t i = nd.begin + 1; i < nd.end && c >= 0; ++i)
                    if (comp_[i] != comp_[nd.begin]) c = -1;
            } else {
                const auto l = node_comp_[static_cast<std::size_t>(nd.left)];
                const auto r = node_comp_[static_cast<std::size_t>(nd.right)];
                c = (l == r) ? l : -1;
            }
            node_comp_[k] = c;
        }
    }

    double lower_bound(std::size_t k, const Eigen::Vector3f& q) const {
        return std::max({core2_[p_], node_core2_[k], Tree::box_dist2(tree_.nodes()[k], q)});
    }

    // Visits node k, whose lower bound is lb, for the query p_.
    void search(std::size_t k, double lb) {
        if (lb >= bound_ || node_comp_[k] == static_cast<std::int64_t>(pc_)) return;
        const auto& nd = tree_.nodes()[k];
        const Eigen::Vector3f& q = tree_.sorted(p_);
        if (nd.left < 0) {
            const double cp = core2_[p_];
            for (std::uint32_t i = nd.begin; i < nd.end; ++i) {
                if (comp_[i] == pc_) continue;
                const double w = std::max({cp, core2_[i], dist2(q, tree_.sorted(i))});
                if (w < bound_) {
                    bound_ = w;
                    found_ = i;
                }
            }
            return;
        }
        const auto l = static_cast<std::size_t>(nd.left);
        const auto r = static_cast<std::size_t>(nd.right);
        const double lbl = lower_bound(l, q), lbr = lower_bound(r, q);
        if (lbl <= lbr) {
            search(l, lbl);
            search(r, lbr);
        } else {
            search(r, lbr);
            search(l, lbl);
        }
    }

    const Tree& tree_;
    std::size_t n_;
    UnionFind uf_;
    std::vector<double> core2_;            // per tree position
    std::vector<double> node_core2_;       // smallest squared core distance below each node
    std::vector<std::int64_t> node_comp_;  // the one component below a node, or -1
    std::vector<std::uint32_t> comp_;      // per tree position
    // Per point, across rounds: other components only merge, so the lightest edge out of p can
    // only get heavier. lb_ is a lower bound on it; cand_ the exact one while it stays valid.
    static constexpr std::uint32_t kNone = 0xffffffffu;
    std::vector<double> lb_;
    std::vector<std::uint32_t> cand_;
    // The current query.
    std::uint32_t p_ = 0, pc_ = 0, found_ = 0;
    double bound_ = kInf;
};

inline std::vector<double> core_from_tree(const Tree& tree, int min_samples) {
    const std::size_t n = tree.order().size();
    std::vector<double> core(n, 0.0);
    if (n == 0) return core;
    const std::size_t k =
        std::min<std::size_t>(static_cast<std::size_t>(std::max(min_samples, 1)), n);
    // Queries in the tree's order: neighbouring queries touch the same nodes.
    const auto& order = tree.order();
    std::vector<double> scratch;
    for (std::size_t i = 0; i < n; ++i)
        core[order[i]] = std::sqrt(tree.kth_dist2(tree.sorted(i), k, scratch));
    return core;
}

inline std::vector<double> core_distances(std::span<const Eigen::Vector3f> points,
                                          int min_samples) {
    return core_from_tree(Tree(points), min_samples);
}

inline std::vector<MstEdge> mutual_reachability_mst(std::span<const Eigen::Vector3f> points,
                                                    std::span<const double> core) {
    const Tree tree(points);
    return Boruvka(tree, core).run();
}

}  // namespace hdbscan_reference
