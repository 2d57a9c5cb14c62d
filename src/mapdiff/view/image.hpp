#pragma once
// An 8-bit RGB picture and its PNG form (libpng's simplified API, Debian libpng-dev).

#include <cstdint>
#include <span>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff::view {

struct Rgb {
    std::uint8_t r = 0, g = 0, b = 0;
    bool operator==(const Rgb&) const = default;
};

struct Image {
    int width = 0;
    int height = 0;
    std::vector<std::uint8_t> rgb;  // row-major, top row first, 3 bytes per pixel

    Image() = default;
    Image(int w, int h, Rgb fill);
    Rgb at(int x, int y) const;
    void set(int x, int y, Rgb c);
};

// Copies `part` into `image` with its top-left corner at (x0, y0), clipped to the image.
void paste(Image& image, const Image& part, int x0, int y0);

Expected<std::vector<std::uint8_t>> encode_png(const Image& image);
// Any PNG libpng reads, converted to 8-bit RGB.
Expected<Image> decode_png(std::span<const std::uint8_t> bytes);

}  // namespace mapdiff::view
