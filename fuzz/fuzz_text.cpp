// libFuzzer driver for the text and KITTI .bin readers: arbitrary bytes give a value or an
// error, never a crash. The extension in the name selects the PTS dialect for odd sizes.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "mapdiff/io/cloud_io.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    const std::string_view bytes(reinterpret_cast<const char*>(data), size);
    auto cloud = mapdiff::io::parse_text(bytes, size % 2 ? "fuzz.pts" : "fuzz.xyz");
    if (cloud) {
        if (auto text = mapdiff::io::encode_text(*cloud, size % 3 ? ' ' : ',', 9)) {
            auto again = mapdiff::io::parse_text(*text, "fuzz-rt.xyz");
            if (!again || again->size() != cloud->size()) __builtin_trap();
        }
    }
    (void)mapdiff::io::parse_kitti_bin(bytes, "fuzz.bin");
    return 0;
}
