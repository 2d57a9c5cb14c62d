#include "mapdiff/eval/object_match.hpp"

#include <cmath>
#include <limits>
#include <numeric>

namespace mapdiff::eval {

namespace {

Eigen::AlignedBox3d grown(const Eigen::AlignedBox3d& b, double m) {
    return Eigen::AlignedBox3d(b.min().array() - m, b.max().array() + m);
}

bool touch(const ObjectBox& a, const ObjectBox& b, double margin_m) {
    return a.appearing == b.appearing && grown(a.box, margin_m).intersects(b.box);
}

double ratio(std::size_t a, std::size_t b) {
    return b ? double(a) / double(b) : std::numeric_limits<double>::quiet_NaN();
}

void add_count(std::vector<std::pair<int, std::size_t>>& counts, int id, std::size_t n) {
    for (auto& [k, m] : counts)
        if (k == id) {
            m += n;
            return;
        }
    counts.emplace_back(id, n);
}

// The true change (index into truth) a mapped object finds, or -1: more than half of its
// members on changes of its kind, and the change holding most of them.
std::ptrdiff_t found_change(const ObjectBox& m, std::span<const ObjectBox> truth) {
    std::size_t on = 0, best = 0;
    std::ptrdiff_t which = -1;
    for (std::size_t t = 0; t < truth.size(); ++t) {
        if (truth[t].appearing != m.appearing) continue;
        for (const auto& [id, n] : m.on_change)
            if (id == truth[t].id) {
                on += n;
                if (n > best) best = n, which = std::ptrdiff_t(t);
            }
    }
    return 2 * on > m.members ? which : -1;
}

void count_truth(ObjectScore& s, const ObjectBox& t, bool found) {
    ++s.truth;
    s.truth_found += found;
    (t.appearing ? s.truth_appearing : s.truth_disappearing)++;
    (t.appearing ? s.found_appearing : s.found_disappearing) += found;
}

}  // namespace

double ObjectScore::precision() const {
    return ratio(mapped_correct, mapped);
}
double ObjectScore::recall() const {
    return ratio(truth_found, truth);
}

std::vector<ObjectBox> merge_boxes(std::span<const ObjectBox> clusters, double margin_m) {
    const std::size_t n = clusters.size();
    std::vector<std::size_t> parent(n);
    std::iota(parent.begin(), parent.end(), 0);
    auto root = [&](std::size_t i) {
        while (parent[i] != i) i = parent[i] = parent[parent[i]];
        return i;
    };
    // Margins on both boxes: two clusters a gap of up to 2 * margin apart are one object.
    for (std::size_t i = 0; i < n; ++i)
        for (std::size_t j = i + 1; j < n; ++j) {
            ObjectBox a = clusters[i];
            a.box = grown(a.box, margin_m);
            if (touch(a, clusters[j], margin_m)) parent[root(i)] = root(j);
        }
    std::vector<ObjectBox> out;
    std::vector<std::size_t> slot(n, n);
    for (std::size_t i = 0; i < n; ++i) {
        const std::size_t r = root(i);
        if (slot[r] == n) {
            slot[r] = out.size();
            out.push_back(clusters[i]);
        } else {
            ObjectBox& o = out[slot[r]];
            o.box.extend(clusters[i].box);
            o.members += clusters[i].members;
            for (const auto& [id, n] : clusters[i].on_change) add_count(o.on_change, id, n);
        }
    }
    return out;
}

ObjectScore score_objects(std::span<const ObjectBox> mapped,
                          std::span<const ObjectBox> truth,
                          std::size_t min_seen) {
    ObjectScore s;
    s.mapped = mapped.size();
    std::vector<char> found(truth.size(), 0);
    for (const ObjectBox& m : mapped) {
        const std::ptrdiff_t t = found_change(m, truth);
        if (t < 0) continue;
        ++s.mapped_correct;
        found[std::size_t(t)] = 1;
    }
    for (std::size_t t = 0; t < truth.size(); ++t)
        if (truth[t].seen_in >= min_seen) count_truth(s, truth[t], found[t] != 0);
    return s;
}

ObjectScore score_objects_by_box(std::span<const ObjectBox> mapped,
                                 std::span<const ObjectBox> truth,
                                 double margin_m,
                                 std::size_t min_seen) {
    ObjectScore s;
    s.mapped = mapped.size();
    for (const ObjectBox& m : mapped)
        for (const ObjectBox& t : truth)
            if (touch(m, t, margin_m)) {
                ++s.mapped_correct;
                break;
            }
    for (const ObjectBox& t : truth) {
        if (t.seen_in < min_seen) continue;
        bool found = false;
        for (const ObjectBox& m : mapped) found = found || touch(m, t, margin_m);
        count_truth(s, t, found);
    }
    return s;
}

}  // namespace mapdiff::eval
