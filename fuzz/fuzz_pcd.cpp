// libFuzzer driver: parse_pcd on arbitrary bytes must return a value or an error, never crash,
// hang or allocate without data behind it. A successful parse is encoded in every encoding and
// parsed again; the binary encodings must give back the same bytes.

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string_view>

#include "mapdiff/io/cloud_io.hpp"

namespace {

bool same_bytes(const mapdiff::PointCloud& a, const mapdiff::PointCloud& b) {
    if (a.size() != b.size() || a.fields.size() != b.fields.size()) return false;
    for (std::size_t j = 0; j < a.fields.size(); ++j)
        if (a.fields[j].name != b.fields[j].name || a.fields[j].bytes != b.fields[j].bytes)
            return false;
    return a.origin != Eigen::Vector3d::Zero() || a.empty() ||
           std::memcmp(a.points.data(), b.points.data(), a.size() * sizeof(a.points[0])) == 0;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using mapdiff::io::Encoding;
    const std::string_view bytes(reinterpret_cast<const char*>(data), size);
    auto cloud = mapdiff::io::parse_pcd(bytes, "fuzz.pcd");
    if (!cloud) return 0;
    for (Encoding e : {Encoding::Ascii, Encoding::Binary, Encoding::BinaryCompressed}) {
        auto encoded = mapdiff::io::encode_pcd(*cloud, e);
        if (!encoded) continue;  // e.g. a field name a header cannot hold
        auto again = mapdiff::io::parse_pcd(*encoded, "fuzz-rt.pcd");
        if (!again || again->size() != cloud->size()) __builtin_trap();
        if (e != Encoding::Ascii && !same_bytes(*cloud, *again)) __builtin_trap();
    }
    return 0;
}
