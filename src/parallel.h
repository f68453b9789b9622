// The one place that decides how many threads a parallel entry point uses.
#pragma once

#include <tbb/task_arena.h>

namespace bvhlab::detail {

// Runs f with at most `threads` worker threads; threads <= 0 means all cores.
template <class F>
void run_with_threads(int threads, F&& f) {
    if (threads <= 0) {
        f();
        return;
    }
    tbb::task_arena arena(threads);
    arena.execute(f);
}

}  // namespace bvhlab::detail
