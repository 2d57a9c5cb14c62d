// libFuzzer driver for parse_ply (see round_trip.hpp for what it checks).

#include "round_trip.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    using mapdiff::io::Encoding;
    return mapdiff::fuzz::round_trip(
        data, size, mapdiff::io::parse_ply, mapdiff::io::encode_ply,
        {Encoding::Ascii, Encoding::Binary, Encoding::BinaryBigEndian});
}
