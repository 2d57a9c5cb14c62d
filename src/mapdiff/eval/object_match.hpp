#pragma once
// Mapped-object precision and recall, the measure of Table I of "Reliable Real-time Change
// Detection and Mapping for 3D LiDARs" (there counted by hand): confirmed change clusters are
// merged into mapped objects, and mapped objects are matched to the true changed objects.
//
//   merge   confirmed clusters of one kind (appearing or disappearing) whose boxes, grown by
//           margin_m, intersect belong to one mapped object (transitively); their member counts
//           add up (a member seen in k scans counts k times);
//   match   (score_objects, by members) a mapped object is correct when more than half of its
//           members lie on true changes of its kind, and it then finds one change: the one that
//           holds most of its members. A box that merely touches a change finds nothing, and one
//           large object spread over ten changes finds at most one. Members "on" a change: the
//           caller's truth (scan points of an appeared object, map voxels holding a point of a
//           removed one); a moved object is one true change of each kind.
//           (score_objects_by_box, the earlier rule, kept for comparison: correct when the
//           object's box, grown by margin_m, intersects the box of a true change of its kind,
//           and every change it touches counts as found.)
//   precision = correct mapped objects / mapped objects;  recall = true changes found / true
//   changes. Both NaN when their denominator is 0.

#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

namespace mapdiff::eval {

struct ObjectBox {
    Eigen::AlignedBox3d box;  // world frame, metres
    bool appearing = true;
    int id = 0;               // truth: the object's id; mapped: unused
    std::size_t seen_in = 0;  // truth: how many scans observed it (the caller counts)
    // Mapped: how many members, and how many of them lie on each true change of its kind
    // (object id, count). Truth: unused.
    std::size_t members = 0;
    std::vector<std::pair<int, std::size_t>> on_change;
};

struct ObjectScore {
    std::size_t mapped = 0, mapped_correct = 0;
    std::size_t truth = 0, truth_found = 0;
    std::size_t truth_appearing = 0, found_appearing = 0;
    std::size_t truth_disappearing = 0, found_disappearing = 0;
    double precision() const;
    double recall() const;
};

// Confirmed clusters merged into mapped objects, as above.
std::vector<ObjectBox> merge_boxes(std::span<const ObjectBox> clusters, double margin_m);

// By members (the measure reported). Truth changes with seen_in < min_seen are left out of
// recall.
ObjectScore score_objects(std::span<const ObjectBox> mapped,
                          std::span<const ObjectBox> truth,
                          std::size_t min_seen = 0);

// The earlier box-touch rule (figures in docs before session 7 used it).
ObjectScore score_objects_by_box(std::span<const ObjectBox> mapped,
                                 std::span<const ObjectBox> truth,
                                 double margin_m,
                                 std::size_t min_seen = 0);

}  // namespace mapdiff::eval
