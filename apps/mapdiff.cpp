// The mapdiff command-line tool: parse, call the library, print (DESIGN.md "Contracts").

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "cli/commands.hpp"
#include "cli/common.hpp"

int main(int argc, char** argv) {
    CLI::App app{"mapdiff: find what changed between a 3D reference map and new scans"};
    app.require_subcommand(1);
    app.set_version_flag("--version", "mapdiff 0.1.0");
    std::vector<std::pair<CLI::App*, std::function<int()>>> commands;
    for (auto add : {mapdiff::cli::add_detect, mapdiff::cli::add_eval, mapdiff::cli::add_info,
                     mapdiff::cli::add_methods, mapdiff::cli::add_demo, mapdiff::cli::add_simulate,
                     mapdiff::cli::add_align, mapdiff::cli::add_sequence, mapdiff::cli::add_bench,
                     mapdiff::cli::add_report, mapdiff::cli::add_render, mapdiff::cli::add_train}) {
        auto run = add(app);
        commands.emplace_back(app.get_subcommands({}).back(), std::move(run));
    }
    try {
        app.parse(argc, argv);
    } catch (const CLI::CallForHelp& e) {
        return app.exit(e);
    } catch (const CLI::CallForVersion& e) {
        return app.exit(e);
    } catch (const CLI::ParseError& e) {
        // One line, the CLI11 message, e.g. "The following argument was not expected: --foo".
        std::fprintf(stderr, "mapdiff: %s (see mapdiff %s--help)\n", e.what(),
                     app.get_subcommands().empty()
                         ? ""
                         : (app.get_subcommands().front()->get_name() + " ").c_str());
        return 2;
    }
    try {
        for (auto& [cmd, run] : commands)
            if (cmd->parsed()) return run();
    } catch (const mapdiff::cli::Failure& e) {
        std::fprintf(stderr, "mapdiff: %s\n", e.what());
        return 1;
    } catch (const std::exception& e) {
        std::fprintf(stderr, "mapdiff: internal error: %s\n", e.what());
        return 3;
    }
    return 0;
}
