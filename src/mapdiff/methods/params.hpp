#pragma once
// Method parameters: each method's config struct lists its members once in a table of
// (key, member pointer, unit, help); parsing `--set key=value`, listing defaults and echoing the
// values used all come from that one table.

#include <charconv>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include "mapdiff/core/expected.hpp"

namespace mapdiff {

// key=value pairs in the order given; later ones win.
using Settings = std::vector<std::pair<std::string, std::string>>;

struct ParamInfo {
    std::string key;
    std::string type;   // "float", "int", "bool", "string"
    std::string value;  // default (from a method's table) or the value in use (from a detector)
    std::string unit;
    std::string help;
};

template <class Config>
struct Param {
    std::string key;
    std::variant<double Config::*, int Config::*, bool Config::*, std::string Config::*> member;
    std::string unit;
    std::string help;
};

namespace detail {
std::string format_double(double v);
Expected<double> parse_double(std::string_view text);
Expected<int> parse_int(std::string_view text);
Expected<bool> parse_bool(std::string_view text);
// Out of line on purpose: inlined into a visit over a config without string members, GCC 12
// reports a false -Warray-bounds on the (never taken) string branch.
void assign_string(std::string& target, const std::string& value);
template <class P>
struct MemberType;
template <class C, class T>
struct MemberType<T C::*> {
    using type = T;
};
}  // namespace detail

template <class Config>
std::vector<ParamInfo> describe(const std::vector<Param<Config>>& table, const Config& config) {
    std::vector<ParamInfo> out;
    for (const auto& p : table) {
        ParamInfo info{p.key, "", "", p.unit, p.help};
        std::visit(
            [&](auto member) {
                using T = std::decay_t<decltype(config.*member)>;
                const T& v = config.*member;
                if constexpr (std::is_same_v<T, double>) {
                    info.type = "float";
                    info.value = detail::format_double(v);
                } else if constexpr (std::is_same_v<T, int>) {
                    info.type = "int";
                    info.value = std::to_string(v);
                } else if constexpr (std::is_same_v<T, bool>) {
                    info.type = "bool";
                    info.value = v ? "true" : "false";
                } else {
                    info.type = "string";
                    detail::assign_string(info.value, v);
                }
            },
            p.member);
        out.push_back(std::move(info));
    }
    return out;
}

// Applies settings over the defaults; an unknown key or a malformed value is an error naming it
// (`more_known`: keys the caller takes itself, listed among the known ones).
template <class Config>
Expected<Config> configure(const std::vector<Param<Config>>& table,
                           const Settings& settings,
                           std::string_view method,
                           Config config = {},
                           std::string_view more_known = {}) {
    for (const auto& [key, text] : settings) {
        const Param<Config>* param = nullptr;
        for (const auto& p : table)
            if (p.key == key) param = &p;
        if (!param) {
            std::string known;
            for (const auto& p : table) known += (known.empty() ? "" : ", ") + p.key;
            if (!more_known.empty()) known.append(known.empty() ? "" : ", ").append(more_known);
            return make_error("unknown parameter '" + key + "' for method " + std::string(method) +
                              " (known: " + (known.empty() ? "none" : known) + ")");
        }
        std::string problem;
        std::visit(
            [&](auto member) {
                // From the member pointer's type, not decltype(config.*member): GCC 12 rejects
                // the latter for some configs (those with string members) in this lambda.
                using T = typename detail::MemberType<decltype(member)>::type;
                if constexpr (std::is_same_v<T, double>) {
                    auto v = detail::parse_double(text);
                    if (v)
                        config.*member = *v;
                    else
                        problem = v.error().message;
                } else if constexpr (std::is_same_v<T, int>) {
                    auto v = detail::parse_int(text);
                    if (v)
                        config.*member = *v;
                    else
                        problem = v.error().message;
                } else if constexpr (std::is_same_v<T, bool>) {
                    auto v = detail::parse_bool(text);
                    if (v)
                        config.*member = *v;
                    else
                        problem = v.error().message;
                } else {
                    detail::assign_string(config.*member, text);
                }
            },
            param->member);
        if (!problem.empty())
            return make_error("parameter '" + key + "' of method " + std::string(method) + ": " +
                              problem);
    }
    return config;
}

}  // namespace mapdiff
