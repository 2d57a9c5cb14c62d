// mapdiff methods: names, parameters, defaults, units.

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "common.hpp"
#include "mapdiff/methods/registry.hpp"

namespace mapdiff::cli {

namespace {

struct MethodsOptions {
    std::string name;
    bool json = false;
};

int run_methods(const MethodsOptions& o) {
    nlohmann::json all = nlohmann::json::array();
    for (const MethodEntry& m : method_registry()) {
        if (!o.name.empty() && m.name != o.name) continue;
        nlohmann::json params = nlohmann::json::array();
        for (const ParamInfo& p : m.defaults)
            params.push_back({{"key", p.key},
                              {"type", p.type},
                              {"default", p.value},
                              {"unit", p.unit},
                              {"help", p.help}});
        all.push_back({{"name", m.name},
                       {"summary", m.summary},
                       {"source", m.source},
                       {"parameters", params}});
    }
    if (all.empty()) throw Failure("unknown method '" + o.name + "'");
    if (o.json) {
        std::printf("%s\n", all.dump(2).c_str());
        return 0;
    }
    for (const auto& m : all) {
        std::printf("%s - %s [%s]\n", m["name"].get<std::string>().c_str(),
                    m["summary"].get<std::string>().c_str(),
                    m["source"].get<std::string>().c_str());
        for (const auto& p : m["parameters"]) {
            std::string value = p["default"].get<std::string>();
            if (!p["unit"].get<std::string>().empty()) value += " " + p["unit"].get<std::string>();
            std::printf("    %-24s %-12s %s\n", p["key"].get<std::string>().c_str(), value.c_str(),
                        p["help"].get<std::string>().c_str());
        }
    }
    return 0;
}

}  // namespace

std::function<int()> add_methods(CLI::App& app) {
    auto o = std::make_shared<MethodsOptions>();
    CLI::App* cmd = app.add_subcommand("methods", "list methods with parameters and defaults");
    cmd->add_option("name", o->name, "show only this method");
    cmd->add_flag("--json", o->json, "print JSON");
    return [o] { return run_methods(*o); };
}

}  // namespace mapdiff::cli
