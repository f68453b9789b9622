"""Which compiled core runs: the copy built for the best instruction set this CPU runs.

The package carries one compiled core an instruction set (CMakeLists.txt, BVHLAB_PYTHON_ISAS):
`_core_x86_64` for any x86-64 CPU, `_core_x86_64_v3` (AVX2) and `_core_x86_64_v4` (AVX-512) on
x86-64; `_core_generic` elsewhere; `_core_native` for the machine it was built on. Importing the
package imports the best one the CPU runs (python/bindings/cpu.cpp asks the CPU) as `bvhlab._core`
(python/bvhlab/_core.py); the environment variable BVHLAB_ISA names another one (`x86-64`,
`x86-64-v3`, ...). Every core builds the same trees and gives the same answers, to the bit (an
any-hit query: the same hit or miss; tests/python/test_isa.py); docs/isa.md has the measurements.
"""

import importlib
import importlib.util
import os

from . import _cpu

# Best first.
PREFERENCE = ("native", "x86-64-v4", "x86-64-v3", "x86-64-v2", "x86-64", "generic")


def _module_name(isa: str) -> str:
    return f"{__package__}._core_{isa.replace('-', '_')}"


def available() -> list[str]:
    """The instruction sets this package carries a core for and this CPU runs, best first."""
    runs = set(_cpu.levels()) | {"native", "generic"}
    return [isa for isa in PREFERENCE if isa in runs and importlib.util.find_spec(_module_name(isa)) is not None]


def choose() -> str:
    """The instruction set whose core this process loads: BVHLAB_ISA's, else the best available."""
    choices = available()
    wanted = os.environ.get("BVHLAB_ISA", "").strip()
    if wanted:
        if wanted not in choices:
            known = "unknown instruction set" if wanted not in PREFERENCE else "not available on this CPU or package"
            raise ImportError(f"BVHLAB_ISA={wanted!r}: {known}; this CPU and package offer {', '.join(choices)}")
        return wanted
    if not choices:
        raise ImportError("bvhlab carries no compiled core this CPU runs (reinstall it for this machine)")
    return choices[0]


def load():
    """The compiled core for choose()."""
    return importlib.import_module(_module_name(choose()))
