#pragma once
// What the caller hands a computation: thread count and callbacks. The library never prints;
// progress and log lines go through these, and a null callback means silence.

#include <chrono>
#include <functional>
#include <string>
#include <string_view>

namespace mapdiff {

struct RunContext {
    int threads = 0;  // 0: all cores
    std::function<void(std::string_view stage, double fraction)> progress;
    std::function<void(std::string_view line)> log;

    void report(std::string_view stage, double fraction) const {
        if (progress) progress(stage, fraction);
    }
    void note(std::string_view line) const {
        if (log) log(line);
    }
};

class Stopwatch {
  public:
    Stopwatch() : start_(std::chrono::steady_clock::now()) {}
    double ms() const {
        return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
            .count();
    }

  private:
    std::chrono::steady_clock::time_point start_;
};

}  // namespace mapdiff
