// libFuzzer driver: parse_las on arbitrary bytes must return a value or an error, never crash.
// A successful parse is also encoded and parsed again, which exercises the writer.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "mapdiff/io/cloud_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string_view bytes(reinterpret_cast<const char*>(data), size);
    auto cloud = mapdiff::io::parse_las(bytes, "fuzz.las");
    if (!cloud) return 0;
    if (auto encoded = mapdiff::io::encode_las(*cloud)) {
        auto again = mapdiff::io::parse_las(*encoded, "fuzz-rt.las");
        if (!again || again->size() != cloud->size()) __builtin_trap();
    }
    return 0;
}
