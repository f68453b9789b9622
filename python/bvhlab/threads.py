"""Thread counts as the core takes them: None for all cores, else 1 .. MAX_THREADS."""

from __future__ import annotations

import numpy as np

from .errors import ParameterError

MAX_THREADS = 4096  # the core's limit (src/parallel.h)


def check_threads(threads: int | None) -> int:
    """The core's thread count (0: all cores); ParameterError (a ValueError) for anything else."""
    if threads is None:
        return 0
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or not 1 <= threads <= MAX_THREADS:
        raise ParameterError(f"threads must be an integer in [1, {MAX_THREADS}] or None (all cores), got {threads!r}")
    return int(threads)
