// The instruction sets this CPU runs, asked of the CPU (cpuid, and whether the operating system
// saves the wider registers) by code compiled for the architecture's baseline, so that it runs
// anywhere. python/bvhlab/isa.py loads the core compiled for the best of them (docs/isa.md).
#include <nanobind/nanobind.h>

namespace nb = nanobind;

NB_MODULE(_cpu, m) {
    m.doc() = "the instruction sets this CPU runs";
    m.def("levels", [] {
        nb::list levels;
#if defined(__x86_64__)
        __builtin_cpu_init();
        levels.append("x86-64");
        if (__builtin_cpu_supports("x86-64-v2")) levels.append("x86-64-v2");
        if (__builtin_cpu_supports("x86-64-v3")) levels.append("x86-64-v3");
        if (__builtin_cpu_supports("x86-64-v4")) levels.append("x86-64-v4");
#endif
        return levels;
    }, "The x86-64 micro-architecture levels this CPU runs, lowest first (none elsewhere).");
}
