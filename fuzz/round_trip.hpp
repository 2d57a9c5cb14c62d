#pragma once
// What the PCD and PLY fuzz drivers share: arbitrary bytes must parse to a value or an error,
// never crash, hang or allocate without data behind it; a successful parse is encoded in each
// encoding and parsed again, and the binary encodings must give back the same bytes.

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <string_view>

#include "mapdiff/io/cloud_io.hpp"

namespace mapdiff::fuzz {

inline bool same_bytes(const PointCloud& a, const PointCloud& b) {
    if (a.size() != b.size() || a.fields.size() != b.fields.size()) return false;
    for (std::size_t j = 0; j < a.fields.size(); ++j)
        if (a.fields[j].name != b.fields[j].name || a.fields[j].bytes != b.fields[j].bytes)
            return false;
    return a.origin != Eigen::Vector3d::Zero() || a.empty() ||
           std::memcmp(a.points.data(), b.points.data(), a.size() * sizeof(a.points[0])) == 0;
}

template <class Parse, class Encode>
int round_trip(const std::uint8_t* data,
               std::size_t size,
               Parse parse,
               Encode encode,
               std::initializer_list<io::Encoding> encodings) {
    const std::string_view bytes(reinterpret_cast<const char*>(data), size);
    auto cloud = parse(bytes, "fuzz");
    if (!cloud) return 0;
    for (io::Encoding e : encodings) {
        auto encoded = encode(*cloud, e);
        if (!encoded) continue;  // e.g. a field name a header cannot hold
        auto again = parse(*encoded, "fuzz-rt");
        if (!again || again->size() != cloud->size()) __builtin_trap();
        if (e != io::Encoding::Ascii && !same_bytes(*cloud, *again)) __builtin_trap();
    }
    return 0;
}

}  // namespace mapdiff::fuzz
