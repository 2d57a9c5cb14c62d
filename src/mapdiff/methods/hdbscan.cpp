#include "mapdiff/methods/hdbscan.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "mapdiff/core/parallel.hpp"

namespace mapdiff::hdbscan {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

inline double lambda_of(double distance) {
    return distance > 0.0 ? 1.0 / distance : kInf;
}

// A small kd-tree that, unlike core::KdTree, exposes its nodes: Boruvka needs per-node bounds
// (box, smallest core distance, single component) to prune. Median split on the widest axis,
// nodes in preorder so that children follow their parent. Boxes are kept in double beside the
// nodes: the box distance is the hot loop of both searches, and a float box would have to be
// converted there every time.
class Tree {
  public:
    struct Node {
        std::uint32_t begin = 0, end = 0;  // range in order()
        std::int32_t left = -1, right = -1;
    };
    struct Box {
        Eigen::Array4d lo, hi;  // the fourth lane 0, so that it adds nothing
    };
    struct Scratch {
        std::vector<double> best, beyond;
        std::vector<std::uint32_t> ids, near, stack;
    };
    // What the k-NN pass knew per point (tree positions throughout): its k nearest found, with
    // their squared distances, and `beyond`, a value no point left out is nearer than.
    struct Neighbours {
        std::size_t k = 0;
        std::vector<std::uint32_t> id;
        std::vector<double> d2, beyond;
    };
    struct Query {
        Eigen::Array4d x;  // as at()
    };

    explicit Tree(std::span<const Eigen::Vector3f> points) {
        items_.resize(points.size());
        for (std::size_t i = 0; i < points.size(); ++i)
            items_[i] = {points[i], static_cast<std::uint32_t>(i)};
        if (!points.empty()) build(0, static_cast<std::uint32_t>(points.size()));
        order_.resize(points.size());
        at_.resize(points.size());
        for (std::size_t i = 0; i < items_.size(); ++i) {
            order_[i] = items_[i].index;
            at_[i] << items_[i].p.cast<double>(), 0.0;
        }
        items_ = {};
    }

    const std::vector<Node>& nodes() const { return nodes_; }
    const std::vector<std::uint32_t>& order() const { return order_; }
    // The point at tree position i, in double (exact), fourth lane 0.
    Query at(std::size_t i) const { return {at_[i]}; }

    // Squared distance in double from float coordinates: dx^2 + dy^2 + dz^2 of the differences,
    // summed in that order. Every stage uses this one formula, so equal distances compare equal
    // everywhere (and these are the values the code before round 9 computed axis by axis).
    double dist2(std::size_t i, const Query& q) const { return sum3(q.x - at_[i]); }

    // Squared distance from q to node k's box, in double as dist2, so that it never exceeds the
    // distance to a point inside. Per axis at most one of lo - q and q - hi is positive, and
    // each rounds as the point distance's difference it bounds; the lanes are summed in dist2's
    // order, so a box distance of 0 or of a point on the box is dist2 exactly.
    double box_dist2(std::size_t k, const Query& q) const {
        const Box& b = boxes_[k];
        return sum3((b.lo - q.x).max(q.x - b.hi).max(0.0));
    }

    // Lower bound on dist2 from any point of node a's box to one of node b's: per axis the gap
    // between the intervals, which rounds as the larger difference it bounds.
    double box_box_dist2(std::size_t a, std::size_t b) const {
        const Box &x = boxes_[a], &y = boxes_[b];
        return sum3((y.lo - x.hi).max(x.lo - y.hi).max(0.0));
    }

    std::vector<std::uint32_t> leaves() const {
        std::vector<std::uint32_t> out;
        for (std::size_t k = 0; k < nodes_.size(); ++k)
            if (nodes_[k].left < 0) out.push_back(static_cast<std::uint32_t>(k));
        return out;
    }

    // For every point of leaf `leaf`: the squared distance to its k-th nearest point (itself
    // included), 1 <= k <= size, into kth[tree position], and when nb.k > 0 its k nearest and
    // `beyond` into nb. The leaf's points are neighbours, so they share one descent: it gathers
    // the leaves that may hold a nearer point than the farthest k-th distance within the leaf,
    // and each point then scans those of them its own bound does not rule out. The k-th value
    // does not depend on the order points are met, so it is the one the plain search gave;
    // which of several tied points are among the k does, and nb's users allow for that.
    void leaf_kth(std::uint32_t leaf,
                  std::size_t k,
                  std::span<double> kth,
                  Neighbours& nb,
                  Scratch& s) const {
        const Node& own = nodes_[leaf];
        const std::size_t m = own.end - own.begin;
        s.best.assign(m * k, kInf);
        s.ids.assign(m * k, 0u);
        s.beyond.assign(m, kInf);
        double reach = 0.0;
        for (std::size_t j = 0; j < m; ++j) {
            scan(own, at(own.begin + j), s.best.data() + j * k, s.ids.data() + j * k, k,
                 s.beyond[j]);
            reach = std::max(reach, s.best[j * k + k - 1]);
        }
        double skipped = kInf;  // the nearest box left out of the gathering
        s.near.clear();
        s.stack.assign(1, 0u);
        while (!s.stack.empty()) {
            const std::uint32_t id = s.stack.back();
            s.stack.pop_back();
            if (id == leaf) continue;
            const double bb = box_box_dist2(leaf, id);
            if (bb >= reach) {
                skipped = std::min(skipped, bb);
                continue;
            }
            const Node& n = nodes_[id];
            if (n.left < 0) {
                s.near.push_back(id);
                continue;
            }
            const auto l = static_cast<std::uint32_t>(n.left),
                       r = static_cast<std::uint32_t>(n.right);
            // The nearer child last, so that it is taken first and its leaves come early.
            if (box_box_dist2(leaf, l) <= box_box_dist2(leaf, r)) {
                s.stack.push_back(r);
                s.stack.push_back(l);
            } else {
                s.stack.push_back(l);
                s.stack.push_back(r);
            }
        }
        for (std::size_t j = 0; j < m; ++j) {
            double* best = s.best.data() + j * k;
            std::uint32_t* ids = s.ids.data() + j * k;
            const Query q = at(own.begin + j);
            for (const std::uint32_t id : s.near) {
                const double b = box_dist2(id, q);
                if (b < best[k - 1])
                    scan(nodes_[id], q, best, ids, k, s.beyond[j]);
                else
                    s.beyond[j] = std::min(s.beyond[j], b);
            }
            const std::size_t pos = own.begin + j;
            kth[pos] = best[k - 1];
            if (nb.k == 0) continue;
            std::copy(best, best + k, nb.d2.begin() + static_cast<std::ptrdiff_t>(pos * k));
            std::copy(ids, ids + k, nb.id.begin() + static_cast<std::ptrdiff_t>(pos * k));
            nb.beyond[pos] = std::min(s.beyond[j], skipped);
        }
    }

  private:
    static constexpr std::uint32_t kLeaf = 16;

    static double sum3(const Eigen::Array4d& v) {
        const Eigen::Array4d s = v * v;
        return s[0] + s[1] + s[2];
    }

    std::int32_t build(std::uint32_t begin, std::uint32_t end) {
        const auto id = static_cast<std::int32_t>(nodes_.size());
        nodes_.emplace_back();
        boxes_.emplace_back();
        Node n;
        n.begin = begin;
        n.end = end;
        Eigen::Vector3f lo = items_[begin].p, hi = lo;
        for (std::uint32_t i = begin + 1; i < end; ++i) {
            lo = lo.cwiseMin(items_[i].p);
            hi = hi.cwiseMax(items_[i].p);
        }
        Box& box = boxes_[static_cast<std::size_t>(id)];
        box.lo << lo.cast<double>(), 0.0;
        box.hi << hi.cast<double>(), 0.0;
        if (end - begin > kLeaf) {
            int axis = 0;
            (hi - lo).maxCoeff(&axis);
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

    // best, ids: the k nearest so far, ascending; beyond: the nearest of those left out.
    void scan(const Node& n,
              const Query& q,
              double* best,
              std::uint32_t* ids,
              std::size_t k,
              double& beyond) const {
        double worst = best[k - 1], out = beyond;  // in registers: best may alias beyond
        for (std::uint32_t i = n.begin; i < n.end; ++i) {
            const double d = dist2(i, q);
            if (d >= worst) {
                out = std::min(out, d);
                continue;
            }
            out = std::min(out, worst);
            std::size_t j = k - 1;
            for (; j > 0 && best[j - 1] > d; --j) {
                best[j] = best[j - 1];
                ids[j] = ids[j - 1];
            }
            best[j] = d;
            ids[j] = i;
            worst = best[k - 1];
        }
        beyond = out;
    }

    struct Item {
        Eigen::Vector3f p;
        std::uint32_t index;
    };
    std::vector<Item> items_;  // only while building
    std::vector<std::uint32_t> order_;
    std::vector<Eigen::Array4d> at_;
    std::vector<Node> nodes_;
    std::vector<Box> boxes_;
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
// lower bound on it, and the edge itself while its far end stays in another component. Most
// searches of later rounds would find nothing lighter than the component's best, so before one
// the subtrees of p's component around p are ruled out with one box query each (rule_out).
// Which of several equally light edges is taken depends on the order points are searched in
// and children visited in; both are as in the first version of this code, and
// tests/test_hdbscan_exact.cpp holds the edges to it.
class Boruvka {
  public:
    Boruvka(const Tree& tree, std::span<const double> core, const Tree::Neighbours* nb = nullptr)
        : tree_(tree), n_(tree.order().size()), uf_(tree.order().size()), nb_(nb) {
        const auto& order = tree_.order();
        core2_.resize(n_);
        for (std::size_t i = 0; i < n_; ++i) core2_[i] = core[order[i]] * core[order[i]];
        const auto& nodes = tree_.nodes();
        node_core2_.assign(nodes.size(), kInf);
        node_comp_.assign(nodes.size(), kNone);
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
        parent_.assign(nodes.size(), kNone);
        leaf_of_.resize(n_);
        for (std::size_t k = 0; k < nodes.size(); ++k) {
            const auto& nd = nodes[k];
            if (nd.left >= 0) {
                parent_[static_cast<std::size_t>(nd.left)] = static_cast<std::uint32_t>(k);
                parent_[static_cast<std::size_t>(nd.right)] = static_cast<std::uint32_t>(k);
            } else {
                for (std::uint32_t i = nd.begin; i < nd.end; ++i)
                    leaf_of_[i] = static_cast<std::uint32_t>(k);
            }
        }
        top_.assign(nodes.size(), kNone);
        tested_.assign(nodes.size(), 0);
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
            ++round_;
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
                double known = 0.0;
                const std::uint32_t q = lightest_known(p, c, known);
                lb_[p] = std::max(lb_[p], known);  // exact when q is known
                if (lb_[p] >= best_w[c]) continue;
                if (q != kNone) {
                    best_w[c] = lb_[p];
                    best_a[c] = p;
                    best_b[c] = q;
                    cand_[p] = q;
                    continue;
                }
                if (rule_out(p, c, best_w[c])) continue;
                p_ = p;
                pc_ = c;
                cp_ = core2_[p];
                q_ = tree_.at(p);
                bound_ = best_w[c];
                found_ = kNone;
                if (child_bound(0) < bound_) search(0);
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
    // p's lightest edge out of c and its weight, when the k-NN pass shows them without a
    // search: the lightest edge to one of p's k nearest outside c is p's lightest when no point
    // left out is as near as its weight (every edge weighs at least the distance); then every
    // edge of that weight is among the k, and of those the search would take the first in its
    // order. Otherwise kNone, and weight a lower bound on that edge: the lighter of the two,
    // which is what a search would have to beat; 0 without the k-NN pass.
    std::uint32_t lightest_known(std::uint32_t p, std::uint32_t c, double& weight) const {
        weight = 0.0;
        if (!nb_) return kNone;
        const double cp = core2_[p];
        const std::size_t k = nb_->k;
        double w = kInf;
        for (std::size_t j = 0; j < k; ++j) {
            const std::uint32_t q = nb_->id[p * k + j];
            if (q == p || comp_[q] == c) continue;
            w = std::min(w, std::max({cp, core2_[q], nb_->d2[p * k + j]}));
        }
        if (!(nb_->beyond[p] > w)) {
            weight = nb_->beyond[p];  // at most w
            return kNone;
        }
        std::uint32_t first = kNone;
        for (std::size_t j = 0; j < k; ++j) {
            const std::uint32_t q = nb_->id[p * k + j];
            if (q == p || comp_[q] == c || std::max({cp, core2_[q], nb_->d2[p * k + j]}) != w)
                continue;
            if (first == kNone || searched_before(p, q, first)) first = q;
        }
        weight = w;
        return first;
    }

    // Whether p's search meets a before b (both outside p's component, both of p's lightest
    // weight, so no node above them is pruned before the first is found): in one leaf by
    // position, else at the node where they part, the child with the smaller bound first, the
    // left one on ties, as search() orders them.
    bool searched_before(std::uint32_t p, std::uint32_t a, std::uint32_t b) const {
        if (leaf_of_[a] == leaf_of_[b]) return a < b;
        const auto& nodes = tree_.nodes();
        const Tree::Query q = tree_.at(p);
        const double cp = core2_[p];
        std::size_t k = 0;
        for (;;) {
            const auto l = static_cast<std::size_t>(nodes[k].left);
            const auto r = static_cast<std::size_t>(nodes[k].right);
            const bool a_left = a < nodes[l].end, b_left = b < nodes[l].end;
            if (a_left == b_left) {
                k = a_left ? l : r;
                continue;
            }
            const double lbl = std::max({cp, node_core2_[l], tree_.box_dist2(l, q)});
            const double lbr = std::max({cp, node_core2_[r], tree_.box_dist2(r, q)});
            return a_left == (lbl <= lbr);
        }
    }

    // Tries to show, for whole subtrees of p's component around p, that none of their points
    // has an edge out lighter than bound; such points fail their search this round whatever
    // else happens, so they need none, and lb_ learns the bound. From the largest such subtree
    // down to p's leaf, each tested once a round.
    bool rule_out(std::uint32_t p, std::uint32_t c, double bound) {
        std::uint32_t k = top_[leaf_of_[p]];
        if (k == kNone) return false;
        const auto& nodes = tree_.nodes();
        for (;;) {
            const auto& nd = nodes[k];
            if (tested_[k] != round_) {
                tested_[k] = round_;
                if (!edge_below(k, c, bound)) {
                    for (std::uint32_t i = nd.begin; i < nd.end; ++i)
                        lb_[i] = std::max(lb_[i], bound);
                    return true;
                }
            }
            if (nd.left < 0) return false;
            const auto l = static_cast<std::uint32_t>(nd.left);
            k = p < nodes[l].end ? l : static_cast<std::uint32_t>(nd.right);
        }
    }

    // Whether some point outside component c may be nearer than bound (in d_mreach^2) to some
    // point of node n, which lies in c.
    bool edge_below(std::uint32_t n, std::uint32_t c, double bound) const {
        const double cn = node_core2_[n];
        if (cn >= bound) return false;
        stack_.assign(1, 0u);
        const auto& nodes = tree_.nodes();
        while (!stack_.empty()) {
            const std::uint32_t k = stack_.back();
            stack_.pop_back();
            if (node_comp_[k] == c) continue;
            const double ck = std::max(cn, node_core2_[k]);
            if (ck >= bound || std::max(ck, tree_.box_box_dist2(n, k)) >= bound) continue;
            const auto& nd = nodes[k];
            if (nd.left >= 0) {
                stack_.push_back(static_cast<std::uint32_t>(nd.left));
                stack_.push_back(static_cast<std::uint32_t>(nd.right));
                continue;
            }
            for (std::uint32_t i = nd.begin; i < nd.end; ++i) {
                if (comp_[i] == c) continue;
                const double ci = std::max(cn, core2_[i]);
                if (ci < bound && std::max(ci, tree_.box_dist2(n, tree_.at(i))) < bound)
                    return true;
            }
        }
        return false;
    }

    void label_nodes() {
        const auto& nodes = tree_.nodes();
        for (std::size_t k = nodes.size(); k-- > 0;) {
            const auto& nd = nodes[k];
            std::uint32_t c;
            if (nd.left < 0) {
                c = comp_[nd.begin];
                for (std::uint32_t i = nd.begin + 1; i < nd.end && c != kNone; ++i)
                    if (comp_[i] != comp_[nd.begin]) c = kNone;
            } else {
                const auto l = node_comp_[static_cast<std::size_t>(nd.left)];
                const auto r = node_comp_[static_cast<std::size_t>(nd.right)];
                c = (l == r) ? l : kNone;
            }
            node_comp_[k] = c;
        }
        // The largest subtree of one component above each node (preorder: parents first).
        for (std::size_t k = 0; k < nodes.size(); ++k) {
            if (node_comp_[k] == kNone) {
                top_[k] = kNone;
                continue;
            }
            const std::uint32_t up = parent_[k];
            top_[k] = (up != kNone && node_comp_[up] == node_comp_[k])
                          ? top_[up]
                          : static_cast<std::uint32_t>(k);
        }
    }

    // Lower bound on d_mreach^2 from p_ to node k, kInf when the node can be skipped for the
    // rest of this search: wholly in p_'s component, or its smallest core distance already no
    // lighter than the bound (which only falls), so the box distance is not needed.
    double child_bound(std::size_t k) const {
        if (node_comp_[k] == pc_) return kInf;
        const double c = std::max(cp_, node_core2_[k]);
        if (c >= bound_) return kInf;
        return std::max(c, tree_.box_dist2(k, q_));
    }

    // Visits node k (not in p_'s component, its bound below bound_) for the query p_. Children
    // nearer by bound first, the left one on ties: this order decides which of several equally
    // light edges is found, so it must stay as it is for results to stay the same.
    void search(std::size_t k) {
        const auto& nd = tree_.nodes()[k];
        if (nd.left < 0) {
            for (std::uint32_t i = nd.begin; i < nd.end; ++i) {
                const double c = std::max(cp_, core2_[i]);
                if (comp_[i] == pc_ || c >= bound_) continue;
                const double w = std::max(c, tree_.dist2(i, q_));
                if (w < bound_) {
                    bound_ = w;
                    found_ = i;
                }
            }
            return;
        }
        const auto l = static_cast<std::size_t>(nd.left);
        const auto r = static_cast<std::size_t>(nd.right);
        const double lbl = child_bound(l), lbr = child_bound(r);
        if (lbl <= lbr) {
            if (lbl < bound_) search(l);
            if (lbr < bound_) search(r);
        } else {
            if (lbr < bound_) search(r);
            if (lbl < bound_) search(l);
        }
    }

    const Tree& tree_;
    std::size_t n_;
    UnionFind uf_;
    const Tree::Neighbours* nb_;
    std::vector<double> core2_;             // per tree position
    std::vector<double> node_core2_;        // smallest squared core distance below each node
    std::vector<std::uint32_t> node_comp_;  // the one component below a node, or kNone
    std::vector<std::uint32_t> comp_;       // per tree position
    // Per point, across rounds: other components only merge, so the lightest edge out of p can
    // only get heavier. lb_ is a lower bound on it; cand_ the exact one while it stays valid.
    static constexpr std::uint32_t kNone = 0xffffffffu;
    std::vector<double> lb_;
    std::vector<std::uint32_t> cand_;
    // Per node: its parent; the largest one-component subtree above it (this round); the round
    // in which rule_out last tested it.
    std::vector<std::uint32_t> parent_, top_, tested_;
    std::vector<std::uint32_t> leaf_of_;  // per tree position
    std::uint32_t round_ = 0;
    mutable std::vector<std::uint32_t> stack_;
    // The current query.
    std::uint32_t p_ = 0, pc_ = 0, found_ = 0;
    double cp_ = 0.0;  // core2_[p_]
    Tree::Query q_{Eigen::Array4d::Zero()};
    double bound_ = kInf;
};

// The single-linkage dendrogram of the tree: internal node n + i merges left[i] and right[i]
// (points are 0..n-1) at distance dist[i]; parents never lie below their children.
struct Dendrogram {
    std::vector<std::uint32_t> left, right, size;
    std::vector<double> dist;
};

Dendrogram single_linkage(std::size_t n, std::span<const MstEdge> mst) {
    std::vector<MstEdge> edges(mst.begin(), mst.end());
    std::sort(edges.begin(), edges.end(), [](const MstEdge& x, const MstEdge& y) {
        if (x.distance != y.distance) return x.distance < y.distance;
        if (x.a != y.a) return x.a < y.a;
        return x.b < y.b;
    });
    Dendrogram d;
    d.left.reserve(edges.size());
    d.right.reserve(edges.size());
    d.size.reserve(edges.size());
    d.dist.reserve(edges.size());
    UnionFind uf(n);
    std::vector<std::uint32_t> node_of(n);  // per union-find root: its dendrogram node
    std::iota(node_of.begin(), node_of.end(), 0u);
    auto size_of = [&](std::uint32_t node) { return node < n ? 1u : d.size[node - n]; };
    for (const auto& e : edges) {
        const std::uint32_t ra = uf.find(e.a), rb = uf.find(e.b);
        if (ra == rb) continue;  // not a tree: ignore the extra edge
        const std::uint32_t na = node_of[ra], nb = node_of[rb];
        d.left.push_back(na);
        d.right.push_back(nb);
        d.size.push_back(size_of(na) + size_of(nb));
        d.dist.push_back(e.distance);
        uf.unite(ra, rb);
        node_of[uf.find(ra)] = static_cast<std::uint32_t>(n + d.dist.size() - 1);
    }
    return d;
}

}  // namespace

std::string validate(const Config& config) {
    if (config.min_cluster_size < 2) return "hdbscan: min_cluster_size must be at least 2";
    if (config.min_samples < 0)
        return "hdbscan: min_samples must be 0 (= min_cluster_size) or more";
    if (config.threads < 0) return "hdbscan: threads must be 0 (all cores) or more";
    return "";
}

namespace {

std::vector<double> core_from_tree(const Tree& tree,
                                   int min_samples,
                                   int threads,
                                   Tree::Neighbours* keep = nullptr) {
    const std::size_t n = tree.order().size();
    std::vector<double> core(n, 0.0);
    if (n == 0) return core;
    const std::size_t k =
        std::min<std::size_t>(static_cast<std::size_t>(std::max(min_samples, 1)), n);
    Tree::Neighbours none;
    Tree::Neighbours& nb = keep ? *keep : none;
    if (keep) {
        nb.k = k;
        nb.id.assign(n * k, 0u);
        nb.d2.assign(n * k, kInf);
        nb.beyond.assign(n, kInf);
    }
    const auto leaves = tree.leaves();
    std::vector<double> kth(n);
    parallel_for_chunks(
        leaves.size(), threads,
        [&](std::size_t begin, std::size_t end) {
            Tree::Scratch scratch;
            for (std::size_t i = begin; i < end; ++i) tree.leaf_kth(leaves[i], k, kth, nb, scratch);
        },
        16);
    const auto& order = tree.order();
    for (std::size_t i = 0; i < n; ++i) core[order[i]] = std::sqrt(kth[i]);
    return core;
}

}  // namespace

std::vector<double> core_distances(std::span<const Eigen::Vector3f> points,
                                   int min_samples,
                                   int threads) {
    return core_from_tree(Tree(points), min_samples, threads);
}

std::vector<MstEdge> mutual_reachability_mst(std::span<const Eigen::Vector3f> points,
                                             std::span<const double> core_distances) {
    const Tree tree(points);
    return Boruvka(tree, core_distances).run();
}

std::vector<MstEdge> mutual_reachability_mst(std::span<const Eigen::Vector3f> points,
                                             int min_samples,
                                             int threads) {
    const Tree tree(points);
    Tree::Neighbours nb;
    const auto core = core_from_tree(tree, min_samples, threads, &nb);
    return Boruvka(tree, core, &nb).run();
}

CondensedTree condense(std::size_t n, std::span<const MstEdge> mst, int min_cluster_size) {
    CondensedTree t;
    t.point_cluster.assign(n, 0);
    t.point_lambda.assign(n, kInf);
    t.parent.push_back(-1);
    t.birth_lambda.push_back(0.0);
    t.death_lambda.push_back(kInf);
    t.stability.push_back(0.0);
    if (n < 2) return t;
    const Dendrogram d = single_linkage(n, mst);
    if (d.dist.size() + 1 != n) return t;  // not spanning: caller error, nothing to condense
    const auto mcs = static_cast<std::uint32_t>(std::max(min_cluster_size, 2));
    auto size_of = [&](std::uint32_t node) { return node < n ? 1u : d.size[node - n]; };

    std::vector<std::uint32_t> stack, kids, pts;
    // Every point below `node` leaves cluster c at lambda.
    auto fall_out = [&](std::uint32_t node, std::int32_t c, double lambda) {
        pts.assign(1, node);
        while (!pts.empty()) {
            const std::uint32_t x = pts.back();
            pts.pop_back();
            if (x < n) {
                t.point_cluster[x] = c;
                t.point_lambda[x] = lambda;
            } else {
                pts.push_back(d.left[x - n]);
                pts.push_back(d.right[x - n]);
            }
        }
    };

    // Work list of (cluster, dendrogram node holding exactly its current points).
    std::vector<std::pair<std::int32_t, std::uint32_t>> work;
    work.emplace_back(0, static_cast<std::uint32_t>(2 * n - 2));
    while (!work.empty()) {
        auto [c, node] = work.back();
        work.pop_back();
        for (;;) {
            const double h = d.dist[node - n];
            const double lambda = lambda_of(h);
            // The components left when every edge of weight h goes at once: collapse the chain
            // of merges at exactly this height.
            kids.clear();
            stack.assign(1, node);
            while (!stack.empty()) {
                const std::uint32_t x = stack.back();
                stack.pop_back();
                for (const std::uint32_t y : {d.right[x - n], d.left[x - n]}) {
                    if (y >= n && d.dist[y - n] == h)
                        stack.push_back(y);
                    else
                        kids.push_back(y);
                }
            }
            std::size_t big = 0;
            std::uint32_t big_kid = 0;
            for (const std::uint32_t y : kids)
                if (size_of(y) >= mcs) {
                    ++big;
                    big_kid = y;
                }
            const double birth = t.birth_lambda[static_cast<std::size_t>(c)];
            double leaving = 0.0;  // points leaving c at this lambda
            if (big >= 2) {
                for (const std::uint32_t y : kids) {
                    leaving += size_of(y);
                    if (size_of(y) < mcs) {
                        fall_out(y, c, lambda);
                        continue;
                    }
                    const auto child = static_cast<std::int32_t>(t.parent.size());
                    t.parent.push_back(c);
                    t.birth_lambda.push_back(lambda);
                    t.death_lambda.push_back(kInf);
                    t.stability.push_back(0.0);
                    work.emplace_back(child, y);
                }
                // Later children are popped first; reverse so that ids follow tree order.
                std::reverse(work.end() - static_cast<std::ptrdiff_t>(big), work.end());
            } else {
                for (const std::uint32_t y : kids) {
                    if (big == 1 && y == big_kid) continue;
                    leaving += size_of(y);
                    fall_out(y, c, lambda);
                }
            }
            if (leaving > 0.0)
                t.stability[static_cast<std::size_t>(c)] += leaving * (lambda - birth);
            if (big != 1) {
                t.death_lambda[static_cast<std::size_t>(c)] = lambda;
                break;
            }
            node = big_kid;  // c goes on, smaller
        }
    }
    return t;
}

Result extract(const CondensedTree& tree, const Config& config) {
    Result r;
    const std::size_t n = tree.point_cluster.size();
    const std::size_t m = tree.parent.size();
    r.labels.assign(n, -1);
    r.probabilities.assign(n, 0.0f);
    if (n == 0 || m == 0) return r;
    if (n < static_cast<std::size_t>(std::max(config.min_cluster_size, 2))) return r;

    std::vector<std::vector<std::int32_t>> children(m);
    for (std::size_t c = 1; c < m; ++c)
        children[static_cast<std::size_t>(tree.parent[c])].push_back(static_cast<std::int32_t>(c));

    std::vector<char> selected(m, 0);
    if (config.selection == Selection::Leaf) {
        for (std::size_t c = 1; c < m; ++c) selected[c] = children[c].empty();
        if (m == 1 && config.allow_single_cluster) selected[0] = 1;
    } else {
        // Bottom-up (children have larger ids): the best total stability below each cluster.
        std::vector<double> best(tree.stability.begin(), tree.stability.end());
        for (std::size_t c = m; c-- > 0;) {
            if (c == 0 && !config.allow_single_cluster) break;
            double below = 0.0;
            for (const auto k : children[c]) below += best[static_cast<std::size_t>(k)];
            if (!children[c].empty() && below > tree.stability[c]) {
                best[c] = below;
            } else {
                selected[c] = 1;  // ties keep the larger cluster, as the reference library
            }
        }
        // Top-down: a selected cluster hides every selection below it.
        std::vector<char> covered(m, 0);
        for (std::size_t c = 0; c < m; ++c) {
            const auto p = tree.parent[c];
            if (p >= 0)
                covered[c] =
                    covered[static_cast<std::size_t>(p)] || selected[static_cast<std::size_t>(p)];
            if (covered[c]) selected[c] = 0;
        }
    }

    // Each cluster's selected ancestor (or itself), -1 when none.
    std::vector<std::int32_t> owner(m, -1);
    for (std::size_t c = 0; c < m; ++c) {
        if (selected[c])
            owner[c] = static_cast<std::int32_t>(c);
        else if (tree.parent[c] >= 0)
            owner[c] = owner[static_cast<std::size_t>(tree.parent[c])];
    }
    // The root, when selected, keeps only the points still in it when it vanished.
    const double root_death = tree.death_lambda[0];
    std::vector<std::int32_t> point_owner(n, -1);
    for (std::size_t i = 0; i < n; ++i) {
        const auto c = tree.point_cluster[i];
        if (c < 0) continue;
        const auto o = owner[static_cast<std::size_t>(c)];
        if (o == 0 && tree.point_lambda[i] < root_death) continue;
        point_owner[i] = o;
    }
    // Labels by the smallest point index of each cluster.
    std::vector<std::int32_t> label_of(m, -1);
    for (std::size_t i = 0; i < n; ++i) {
        const auto o = point_owner[i];
        if (o < 0) continue;
        auto& l = label_of[static_cast<std::size_t>(o)];
        if (l < 0) {
            l = r.cluster_count++;
            r.stabilities.push_back(tree.stability[static_cast<std::size_t>(o)]);
        }
        r.labels[i] = l;
    }
    // Membership: lambda_p / the largest lambda of any point in the cluster.
    std::vector<double> max_lambda(static_cast<std::size_t>(r.cluster_count), 0.0);
    for (std::size_t i = 0; i < n; ++i)
        if (r.labels[i] >= 0) {
            auto& ml = max_lambda[static_cast<std::size_t>(r.labels[i])];
            ml = std::max(ml, tree.point_lambda[i]);
        }
    for (std::size_t i = 0; i < n; ++i) {
        if (r.labels[i] < 0) continue;
        const double lp = tree.point_lambda[i];
        const double ml = max_lambda[static_cast<std::size_t>(r.labels[i])];
        double p = 1.0;
        if (std::isinf(ml))
            p = std::isinf(lp) ? 1.0 : 0.0;
        else if (ml > 0.0)
            p = std::min(lp, ml) / ml;
        r.probabilities[i] = static_cast<float>(p);
    }
    return r;
}

Expected<Result> cluster(std::span<const Eigen::Vector3f> points, const Config& config) {
    if (auto msg = validate(config); !msg.empty()) return make_error(std::move(msg));
    std::vector<std::uint32_t> finite;
    finite.reserve(points.size());
    for (std::size_t i = 0; i < points.size(); ++i)
        if (points[i].allFinite()) finite.push_back(static_cast<std::uint32_t>(i));
    std::vector<Eigen::Vector3f> pts;
    const bool all_finite = finite.size() == points.size();
    if (!all_finite) {
        pts.reserve(finite.size());
        for (const auto i : finite) pts.push_back(points[i]);
    }
    const std::span<const Eigen::Vector3f> use =
        all_finite ? points : std::span<const Eigen::Vector3f>(pts);
    const int min_samples = config.min_samples > 0 ? config.min_samples : config.min_cluster_size;
    const auto mst = mutual_reachability_mst(use, min_samples, config.threads);
    const auto tree = condense(use.size(), mst, config.min_cluster_size);
    Result sub = extract(tree, config);
    if (all_finite) return sub;
    Result r;
    r.labels.assign(points.size(), -1);
    r.probabilities.assign(points.size(), 0.0f);
    r.stabilities = std::move(sub.stabilities);
    r.cluster_count = sub.cluster_count;
    for (std::size_t j = 0; j < finite.size(); ++j) {
        r.labels[finite[j]] = sub.labels[j];
        r.probabilities[finite[j]] = sub.probabilities[j];
    }
    return r;
}

}  // namespace mapdiff::hdbscan
