// The one place that decides how many threads a parallel entry point uses.
#pragma once

#include <tbb/task_arena.h>

#include <stdexcept>
#include <string>

namespace bvhlab::detail {

// More threads than any machine this runs on has; a task arena asked for far more fails.
inline constexpr int kMaxThreads = 4096;

// Runs f with at most `threads` worker threads; threads <= 0 means all cores.
template <class F>
void run_with_threads(int threads, F&& f) {
    if (threads > kMaxThreads)
        throw std::invalid_argument("threads must be at most " + std::to_string(kMaxThreads) + ", got " +
                                    std::to_string(threads));
    if (threads <= 0) {
        f();
        return;
    }
    tbb::task_arena arena(threads);
    arena.execute(f);
}

}  // namespace bvhlab::detail
