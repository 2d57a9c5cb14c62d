#include "mapdiff/methods/params.hpp"

#include <cmath>
#include <cstdio>

namespace mapdiff::detail {

std::string format_double(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", v);
    return buf;
}

Expected<double> parse_double(std::string_view text) {
    double v = 0.0;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(v))
        return make_error("'" + std::string(text) + "' is not a finite number");
    return v;
}

Expected<int> parse_int(std::string_view text) {
    int v = 0;
    auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || end != text.data() + text.size())
        return make_error("'" + std::string(text) + "' is not an integer");
    return v;
}

Expected<bool> parse_bool(std::string_view text) {
    if (text == "true" || text == "1" || text == "on" || text == "yes") return true;
    if (text == "false" || text == "0" || text == "off" || text == "no") return false;
    return make_error("'" + std::string(text) + "' is not a boolean (true/false)");
}

}  // namespace mapdiff::detail
