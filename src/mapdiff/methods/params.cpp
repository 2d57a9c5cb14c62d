#include "mapdiff/methods/params.hpp"

#include <cmath>
#include <cstdio>

namespace mapdiff::detail {

namespace {
// Appending instead of "'" + std::string(text) + ...: GCC 12 gives a false -Wrestrict there.
Error quoted_error(std::string_view text, std::string_view what) {
    std::string message(1, '\'');
    message.append(text).append("' ").append(what);
    return make_error(std::move(message));
}
}  // namespace

std::string format_double(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", v);
    return buf;
}

Expected<double> parse_double(std::string_view text) {
    double v = 0.0;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(v))
        return quoted_error(text, "is not a finite number");
    return v;
}

Expected<int> parse_int(std::string_view text) {
    int v = 0;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || end != text.data() + text.size())
        return quoted_error(text, "is not an integer");
    return v;
}

Expected<bool> parse_bool(std::string_view text) {
    if (text == "true" || text == "1" || text == "on" || text == "yes") return true;
    if (text == "false" || text == "0" || text == "off" || text == "no") return false;
    return quoted_error(text, "is not a boolean (true/false)");
}

void assign_string(std::string& target, const std::string& value) {
    target = value;
}

}  // namespace mapdiff::detail
