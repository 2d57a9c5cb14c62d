#include "mapdiff/methods/annotate.hpp"

namespace mapdiff {

namespace {
void put(PointCloud& cloud,
         const std::string& name,
         ScalarType type,
         std::span<const std::byte> bytes) {
    Field& f = cloud.add_field(name, type);
    std::copy(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(f.bytes.size()),
              f.bytes.begin());
}

template <class T>
void put(PointCloud& cloud, const std::string& name, const std::vector<T>& values) {
    put(cloud, name, scalar_type_of<T>(), std::as_bytes(std::span<const T>(values)));
}
}  // namespace

PointCloud annotate_scan(const PointCloud& scan, const ChangeResult& result) {
    PointCloud out = result.output_points ? *result.output_points : scan;
    put(out, "change", result.scan_change);
    put(out, "score", result.scan_score);
    for (const Field& f : result.scan_fields) put(out, f.name, f.type, f.bytes);
    return out;
}

PointCloud annotate_reference(const PointCloud& reference, const ChangeResult& result) {
    PointCloud out;
    if (result.reference_points.empty()) {
        out = reference;
    } else {
        out.origin = reference.origin;
        out.points = result.reference_points;
        out.width = static_cast<std::uint32_t>(out.points.size());
    }
    if (result.reference_change.size() != out.size()) return out;  // no reference side computed
    put(out, "change", result.reference_change);
    put(out, "score", result.reference_score);
    put(out, "observed", result.reference_observed);
    return out;
}

}  // namespace mapdiff
