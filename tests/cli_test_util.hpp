#pragma once
// What the CLI tests share: run the built mapdiff with arguments and capture exit code, stdout
// and stderr; read a file whole; a fresh scratch folder per test.

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace mapdiff::test {

struct CliRun {
    int exit_code = -1;
    std::string out, err;
};

inline std::string slurp(const std::filesystem::path& p) {
    std::ifstream in(p);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}

// Runs `mapdiff ARGS` (a shell command line) with its output captured in files under `dir`,
// named by this process's id: CTest runs the cases of one binary side by side.
inline CliRun run_cli(const std::string& args, const std::filesystem::path& dir) {
    std::filesystem::create_directories(dir);
    const std::string pid = std::to_string(::getpid());
    const std::filesystem::path out = dir / ("stdout_" + pid + ".txt"),
                                err = dir / ("stderr_" + pid + ".txt");
    std::string cmd(MAPDIFF_CLI);
    cmd.append(" ")
        .append(args)
        .append(" >")
        .append(out.string())
        .append(" 2>")
        .append(err.string());
    const int status = std::system(cmd.c_str());
    CliRun r;
    r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    r.out = slurp(out);
    r.err = slurp(err);
    return r;
}

// An empty folder named after the running test, under the system's temporary folder.
inline std::filesystem::path fresh_test_dir(const std::string& prefix) {
    const auto dir =
        std::filesystem::temp_directory_path() /
        std::string(prefix).append(::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir);
    std::filesystem::create_directories(dir);
    return dir;
}

}  // namespace mapdiff::test
