#pragma once
// Internal to the PCD and PLY codecs (not a public header): a cloud seen as a list of per-point
// scalar columns, the text form of one scalar, and the conventions both formats share for the
// double-precision origin and the sensor pose.
//
// Origin convention. A file always stores world coordinates. A cloud with a zero origin is
// written as float32 x y z, byte for byte. A cloud with a nonzero origin is written as float64
// world coordinates (origin + point, in double) plus a comment "mapdiff origin X Y Z"; PCL and
// other readers ignore the comment and see exact world coordinates, while our reader subtracts
// the same origin again so that the float32 points come back bit-identical. Float64 files
// without that comment (from other tools) get the rounded centre of their bounding box as
// origin, which keeps precision for UTM-sized coordinates.

#include <Eigen/Geometry>
#include <array>
#include <concepts>
#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "mapdiff/core/expected.hpp"
#include "mapdiff/core/point_cloud.hpp"

namespace mapdiff::io::detail {

// --- building one-line messages without operator+ (GCC 12 -Wrestrict false positives) ---
inline void append_part(std::string& s, std::string_view v) {
    s.append(v);
}
inline void append_part(std::string& s, char c) {
    s.push_back(c);
}
template <std::integral T>
void append_part(std::string& s, T v) {
    s.append(std::to_string(v));
}
template <class... Parts>
std::string cat(const Parts&... parts) {
    std::string s;
    (append_part(s, parts), ...);
    return s;
}
// A token from an input file, safe to quote in a one-line message.
std::string quote(std::string_view token);

// --- columns ---
// One scalar per point in memory: the value of point i starts at data + i * stride.
struct ColumnView {
    std::string name;
    ScalarType type;
    const std::byte* data;
    std::size_t stride;
};

// The columns a writer emits: x y z first, then every field in order.
struct WriteColumns {
    std::vector<ColumnView> columns;
    std::vector<double> world;  // storage for float64 world coordinates (nonzero origin)
};
// Fails (message without file name) on a field name a header cannot hold: empty, containing
// whitespace, duplicated, or x/y/z.
Expected<WriteColumns> write_columns(const PointCloud& cloud);
bool has_origin(const PointCloud& cloud);

// Builds a cloud from parsed columns, which must include x y z as float32 or float64 (see the
// origin convention above; `origin` is the value of a "mapdiff origin" comment, if any).
// Message without file name on failure.
Expected<PointCloud> cloud_from_columns(std::vector<Field> columns,
                                        const std::optional<Eigen::Vector3d>& origin);

// p + k, except that an empty buffer's null data() stays null (null + k is undefined).
template <class Byte>
Byte* advance(Byte* p, std::size_t k) {
    return p ? p + k : p;
}

// Copies n values of `size` bytes from src (stride src_stride) to dst (stride dst_stride).
void copy_strided(std::byte* dst,
                  std::size_t dst_stride,
                  const std::byte* src,
                  std::size_t src_stride,
                  std::size_t size,
                  std::size_t n);
// Reverses the byte order of n consecutive values of `size` bytes.
void byteswap_values(std::byte* data, std::size_t size, std::size_t n);

// --- text ---
// Splits off the next token (separated by spaces, tabs, CR); empty when none is left.
std::string_view next_token(std::string_view& s);
std::vector<std::string_view> split_tokens(std::string_view s);
// Parses a whole token as `type` into out (scalar_size(type) bytes). Accepts nan/inf for floats.
bool parse_scalar(std::string_view token, ScalarType type, std::byte* out);
bool parse_double(std::string_view token, double& out);
bool parse_uint(std::string_view token, std::uint64_t& out);
// Shortest text that reads back to the same value (std::to_chars).
void append_scalar(std::string& out, ScalarType type, const std::byte* value);
void append_double(std::string& out, double value);

// "mapdiff origin X Y Z": the origin, when `text` (a comment's body) is exactly that.
std::optional<Eigen::Vector3d> parse_origin_comment(std::string_view text);
std::string origin_comment(const Eigen::Vector3d& origin);

// Viewpoint as PCD writes it: tx ty tz qw qx qy qz.
using Viewpoint = std::array<double, 7>;
// Empty optional for identity; error text for a non-finite or zero-length quaternion.
Expected<std::optional<Eigen::Isometry3d>> pose_from_viewpoint(const Viewpoint& v);
Viewpoint viewpoint_from_pose(const std::optional<Eigen::Isometry3d>& pose);
void append_viewpoint(std::string& out, const Viewpoint& v);

}  // namespace mapdiff::io::detail
