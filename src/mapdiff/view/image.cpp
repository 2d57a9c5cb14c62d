#include "mapdiff/view/image.hpp"

#include <png.h>

#include <algorithm>
#include <cstring>

namespace mapdiff::view {

Image::Image(int w, int h, Rgb fill) : width(w), height(h), rgb(std::size_t(w) * h * 3) {
    for (std::size_t i = 0; i < rgb.size(); i += 3) {
        rgb[i] = fill.r;
        rgb[i + 1] = fill.g;
        rgb[i + 2] = fill.b;
    }
}

Rgb Image::at(int x, int y) const {
    const std::size_t i = (std::size_t(y) * width + x) * 3;
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
}

void Image::set(int x, int y, Rgb c) {
    const std::size_t i = (std::size_t(y) * width + x) * 3;
    rgb[i] = c.r;
    rgb[i + 1] = c.g;
    rgb[i + 2] = c.b;
}

void paste(Image& image, const Image& part, int x0, int y0) {
    const int x_begin = std::max(0, x0), x_end = std::min(image.width, x0 + part.width);
    if (x_end <= x_begin) return;
    for (int y = std::max(0, y0); y < std::min(image.height, y0 + part.height); ++y)
        std::memcpy(&image.rgb[(std::size_t(y) * image.width + x_begin) * 3],
                    &part.rgb[(std::size_t(y - y0) * part.width + (x_begin - x0)) * 3],
                    std::size_t(x_end - x_begin) * 3);
}

Expected<std::vector<std::uint8_t>> encode_png(const Image& image) {
    if (image.width <= 0 || image.height <= 0) return make_error("PNG: empty image");
    png_image info{};
    info.version = PNG_IMAGE_VERSION;
    info.width = static_cast<png_uint_32>(image.width);
    info.height = static_cast<png_uint_32>(image.height);
    info.format = PNG_FORMAT_RGB;
    png_alloc_size_t size = 0;  // first call: how many bytes
    if (!png_image_write_to_memory(&info, nullptr, &size, 0, image.rgb.data(), 0, nullptr))
        return make_error(std::string("PNG: ") + info.message);
    std::vector<std::uint8_t> out(size);
    if (!png_image_write_to_memory(&info, out.data(), &size, 0, image.rgb.data(), 0, nullptr))
        return make_error(std::string("PNG: ") + info.message);
    out.resize(size);
    return out;
}

Expected<Image> decode_png(std::span<const std::uint8_t> bytes) {
    png_image info{};
    info.version = PNG_IMAGE_VERSION;
    if (!png_image_begin_read_from_memory(&info, bytes.data(), bytes.size()))
        return make_error(std::string("PNG: ") + info.message);
    info.format = PNG_FORMAT_RGB;
    Image image(static_cast<int>(info.width), static_cast<int>(info.height), Rgb{});
    if (!png_image_finish_read(&info, nullptr, image.rgb.data(), 0, nullptr)) {
        png_image_free(&info);
        return make_error(std::string("PNG: ") + info.message);
    }
    return image;
}

}  // namespace mapdiff::view
