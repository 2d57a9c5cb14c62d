#pragma once
// The one parallel backend (TBB). The caller gives the thread count (0 = all cores); the arena is
// local to the call, so nothing changes process-wide.

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <cstddef>

namespace mapdiff {

// Calls body(begin, end) over chunks of [0, n). Each index is visited once; bodies that write
// only their own indices give results independent of the thread count.
template <class Body>
void parallel_for_chunks(std::size_t n, int threads, Body&& body, std::size_t grain = 1024) {
    if (n == 0) return;
    if (threads == 1 || n <= grain) {
        body(std::size_t{0}, n);
        return;
    }
    tbb::task_arena arena(threads > 0 ? threads : tbb::task_arena::automatic);
    arena.execute([&] {
        tbb::parallel_for(
            tbb::blocked_range<std::size_t>(0, n, grain),
            [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
    });
}

}  // namespace mapdiff
