"""Box corners as the area and visibility methods take them: one box as two (3,) corners, or
k boxes as two (k, 3) arrays."""

from __future__ import annotations

import numpy as np


def check_boxes(box_min, box_max) -> tuple[np.ndarray, np.ndarray, bool]:
    """(lo, hi) as contiguous (k, 3) float32 arrays, and whether one box was given."""
    lo = np.atleast_2d(np.asarray(box_min, dtype=np.float32))
    hi = np.atleast_2d(np.asarray(box_max, dtype=np.float32))
    if lo.shape != hi.shape or lo.ndim != 2 or lo.shape[1] != 3:
        raise ValueError(f"box_min and box_max must both be (3,) or (k, 3), got {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise ValueError("box corners must be finite")
    if np.any(lo > hi):
        raise ValueError("box_min must not exceed box_max")
    return np.ascontiguousarray(lo), np.ascontiguousarray(hi), np.ndim(box_min) == 1
