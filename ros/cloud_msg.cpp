#include "cloud_msg.hpp"

#include <bit>
#include <cstring>
#include <optional>

#include "mapdiff/io/scalar_columns.hpp"

namespace mapdiff::ros1 {

using io::detail::cat;

namespace {

std::optional<ScalarType> scalar_type(std::uint8_t datatype) {
    switch (datatype) {
        case PointField::INT8:
            return ScalarType::Int8;
        case PointField::UINT8:
            return ScalarType::UInt8;
        case PointField::INT16:
            return ScalarType::Int16;
        case PointField::UINT16:
            return ScalarType::UInt16;
        case PointField::INT32:
            return ScalarType::Int32;
        case PointField::UINT32:
            return ScalarType::UInt32;
        case PointField::FLOAT32:
            return ScalarType::Float32;
        case PointField::FLOAT64:
            return ScalarType::Float64;
        default:
            return std::nullopt;
    }
}

std::uint8_t datatype(ScalarType type) {
    switch (type) {
        case ScalarType::Int8:
            return PointField::INT8;
        case ScalarType::UInt8:
            return PointField::UINT8;
        case ScalarType::Int16:
            return PointField::INT16;
        case ScalarType::UInt16:
            return PointField::UINT16;
        case ScalarType::Int32:
            return PointField::INT32;
        case ScalarType::UInt32:
            return PointField::UINT32;
        case ScalarType::Float32:
            return PointField::FLOAT32;
        default:
            return PointField::FLOAT64;  // float64, and the 64-bit integers converted
    }
}

// "" when the message's layout is consistent with its data.
std::string check_layout(const PointCloud2& msg) {
    const std::uint64_t n = std::uint64_t{msg.width} * msg.height;
    if (n == 0) return {};
    if (std::uint64_t{msg.point_step} * msg.width > msg.row_step)
        return cat("row_step ", msg.row_step, " is less than width ", msg.width, " x point_step ",
                   msg.point_step);
    if (std::uint64_t{msg.row_step} * msg.height > msg.data.size())
        return cat("data holds ", msg.data.size(), " bytes, less than height ", msg.height,
                   " x row_step ", msg.row_step);
    return {};
}

// One column per scalar of the message: name (or name_k), type, deinterleaved values.
Expected<std::vector<Field>> read_columns(const PointCloud2& msg) {
    const std::size_t n = std::size_t{msg.width} * msg.height;
    std::vector<Field> columns;
    for (const PointField& f : msg.fields) {
        if (f.name.empty() || f.count == 0) continue;  // padding
        const auto type = scalar_type(f.datatype);
        if (!type)
            return make_error(cat("field ", io::detail::quote(f.name), " has unknown datatype ",
                                  int{f.datatype}));
        const std::size_t size = scalar_size(*type);
        if (std::uint64_t{f.offset} + std::uint64_t{f.count} * size > msg.point_step)
            return make_error(cat("field ", io::detail::quote(f.name), " reaches past point_step ",
                                  msg.point_step));
        for (std::uint32_t k = 0; k < f.count; ++k) {
            std::string name =
                f.count == 1 ? to_std(f.name) : cat(std::string_view(f.name), "_", k);
            for (const Field& c : columns)
                if (c.name == name) return make_error(cat("two fields are named '", name, "'"));
            Field column(name, *type, n);
            const std::size_t offset = f.offset + k * size;
            for (std::uint32_t r = 0; r < msg.height; ++r)
                io::detail::copy_strided(column.bytes.data() + std::size_t{r} * msg.width * size,
                                         size,
                                         reinterpret_cast<const std::byte*>(msg.data.data()) +
                                             std::size_t{r} * msg.row_step + offset,
                                         msg.point_step, size, msg.width);
            if (msg.is_bigendian) io::detail::byteswap_values(column.bytes.data(), size, n);
            columns.push_back(std::move(column));
        }
    }
    return columns;
}

}  // namespace

Expected<PointCloud> from_msg(const PointCloud2& msg, const std::string& name) {
    const auto fail = [&](const std::string& problem) {
        return make_error(cat(name, ": ", problem));
    };
    if (std::string problem = check_layout(msg); !problem.empty()) return fail(problem);
    auto columns = read_columns(msg);
    if (!columns) return fail(columns.error().message);
    auto cloud = io::detail::cloud_from_columns(std::move(columns).value(), std::nullopt);
    if (!cloud) return fail(cloud.error().message);
    // Keep the organized shape (an empty message stays an empty, unorganized cloud).
    if (!cloud->empty()) {
        cloud->width = msg.width;
        cloud->height = msg.height;
    }
    return cloud;
}

Expected<PointCloud2> to_msg(const PointCloud& cloud) {
    static_assert(std::endian::native == std::endian::little, "PointCloud2 written little-endian");
    if (std::string problem = check_consistency(cloud); !problem.empty())
        return make_error(std::move(problem));
    auto written = io::detail::write_columns(cloud);
    if (!written) return written.error();
    const std::vector<io::detail::ColumnView>& columns = written->columns;
    PointCloud2 msg;
    std::uint32_t step = 0;
    for (const io::detail::ColumnView& c : columns) {
        PointField f;
        f.name = to_msg_string(c.name);
        f.offset = step;
        f.datatype = datatype(c.type);
        f.count = 1;
        step += static_cast<std::uint32_t>(scalar_size(c.type));  // int64 -> float64: 8 too
        msg.fields.push_back(f);
    }
    const std::size_t n = cloud.size();
    msg.height = cloud.organized() ? cloud.height : 1;
    msg.width = cloud.organized() ? cloud.width : static_cast<std::uint32_t>(n);
    msg.point_step = step;
    msg.row_step = step * msg.width;
    msg.is_bigendian = false;
    msg.is_dense = count_nonfinite(cloud) == 0;
    msg.data.resize(n * step);
    auto* out = reinterpret_cast<std::byte*>(msg.data.data());
    for (std::size_t j = 0; j < columns.size(); ++j) {
        const io::detail::ColumnView& c = columns[j];
        std::byte* dst = out + msg.fields[j].offset;
        if (c.type == ScalarType::Int64 || c.type == ScalarType::UInt64) {
            for (std::size_t i = 0; i < n; ++i) {
                std::int64_t s;
                std::uint64_t u;
                std::memcpy(&s, c.data + i * c.stride, 8);
                std::memcpy(&u, c.data + i * c.stride, 8);
                const double v =
                    c.type == ScalarType::Int64 ? static_cast<double>(s) : static_cast<double>(u);
                std::memcpy(dst + i * step, &v, 8);
            }
        } else {
            io::detail::copy_strided(dst, step, c.data, c.stride, scalar_size(c.type), n);
        }
    }
    return msg;
}

}  // namespace mapdiff::ros1
