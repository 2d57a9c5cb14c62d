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
            out[slot[r]].box.extend(clusters[i].box);
        }
    }
    return out;
}

ObjectScore score_objects(std::span<const ObjectBox> mapped,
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
        ++s.truth;
        bool found = false;
        for (const ObjectBox& m : mapped) found = found || touch(m, t, margin_m);
        s.truth_found += found;
        (t.appearing ? s.truth_appearing : s.truth_disappearing)++;
        (t.appearing ? s.found_appearing : s.found_disappearing) += found;
    }
    return s;
}

}  // namespace mapdiff::eval
