#pragma once
// Mapped-object precision and recall, the measure of Table I of "Reliable Real-time Change
// Detection and Mapping for 3D LiDARs" (there counted by hand): confirmed change clusters are
// merged into mapped objects, and mapped objects are matched to the true changed objects by box.
//
//   merge   confirmed clusters of one kind (appearing or disappearing) whose boxes, grown by
//           margin_m, intersect belong to one mapped object (transitively);
//   match   a mapped object is correct when its box, grown by margin_m, intersects the box of a
//           true change of the same kind: an appeared object's current box, a removed object's
//           reference box; a moved object is one true change of each kind.
//   precision = correct mapped objects / mapped objects;  recall = true changes matched / true
//   changes. Both NaN when their denominator is 0.

#include <Eigen/Geometry>
#include <cstddef>
#include <span>
#include <vector>

namespace mapdiff::eval {

struct ObjectBox {
    Eigen::AlignedBox3d box;  // world frame, metres
    bool appearing = true;
    int id = 0;               // truth: the object's id; mapped: unused
    std::size_t seen_in = 0;  // truth: how many scans observed it (the caller counts)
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

ObjectScore score_objects(std::span<const ObjectBox> mapped,
                          std::span<const ObjectBox> truth,
                          double margin_m,
                          std::size_t min_seen = 0);

}  // namespace mapdiff::eval
