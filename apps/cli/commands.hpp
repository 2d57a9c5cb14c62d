#pragma once

#include <CLI/CLI.hpp>
#include <functional>

namespace mapdiff::cli {

// Each adds its subcommand to `app` and returns the function that runs it (exit code).
std::function<int()> add_detect(CLI::App& app);
std::function<int()> add_eval(CLI::App& app);
std::function<int()> add_info(CLI::App& app);
std::function<int()> add_methods(CLI::App& app);
std::function<int()> add_demo(CLI::App& app);
std::function<int()> add_align(CLI::App& app);
std::function<int()> add_simulate(CLI::App& app);
std::function<int()> add_sequence(CLI::App& app);
std::function<int()> add_bench(CLI::App& app);
std::function<int()> add_report(CLI::App& app);
std::function<int()> add_render(CLI::App& app);
std::function<int()> add_train(CLI::App& app);

}  // namespace mapdiff::cli
