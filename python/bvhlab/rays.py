"""Ray batches: the (n, 8) float32 layout `ox oy oz tmin dx dy dz tmax`, and common casters."""

from __future__ import annotations

import numpy as np

from . import _core
from .errors import RayError

COLUMNS = ("ox", "oy", "oz", "tmin", "dx", "dy", "dz", "tmax")


def check_rays(rays: object) -> np.ndarray:
    """Returns `rays` as a C-contiguous (n, 8) float32 array, or raises naming the problem.

    Rays of any float dtype are taken: float64 (or float16) batches are converted to float32
    once, here, rounding each value to the nearest float32 (the tracer's precision), so a
    float64 batch and its float32 rounding give identical answers. A finite value beyond
    float32's range is refused by ray and column. The values themselves (finite origins,
    non-zero directions, tmin <= tmax) are checked by the core when the rays are traced.
    """
    if not isinstance(rays, np.ndarray):
        raise TypeError(f"rays must be a numpy array of shape (n, 8), got {type(rays).__name__}")
    if not np.issubdtype(rays.dtype, np.floating):
        raise TypeError(f"rays must have a float dtype (float32 is traced as it is), got {rays.dtype}")
    if rays.ndim != 2 or rays.shape[1] != 8:
        raise RayError(f"rays must have shape (n, 8) ({' '.join(COLUMNS)}), got {rays.shape}")
    if rays.dtype == np.float32:
        return np.ascontiguousarray(rays)
    with np.errstate(over="ignore"):
        converted = np.ascontiguousarray(rays, dtype=np.float32)
    with np.errstate(invalid="ignore"):
        overflow = np.isfinite(rays) & ~np.isfinite(converted)
    if overflow.any():
        i, k = (int(x) for x in np.argwhere(overflow)[0])
        raise RayError(f"ray {i}: {COLUMNS[k]} is {float(rays[i, k])!r}, beyond the range of float32")
    return converted


RAY_FILE_SUFFIXES = (".npy", ".parquet")


def load_rays(path) -> np.ndarray:
    """A ray batch from a file: `.npy` (an (n, 8) array of any float dtype, in the column order
    ox oy oz tmin dx dy dz tmax) or `.parquet` (columns named ox .. tmax, in any order; others
    are ignored). Returns it as check_rays does; errors name the file."""
    from pathlib import Path

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in RAY_FILE_SUFFIXES:
        raise RayError(f"{path}: unknown ray file type {suffix!r} (expected {' or '.join(RAY_FILE_SUFFIXES)})")
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such ray file")
    try:
        if suffix == ".npy":
            rays = np.load(path, allow_pickle=False)
        else:
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            missing = [c for c in COLUMNS if c not in table.column_names]
            if missing:
                raise RayError(f"columns {', '.join(missing)} missing (a ray file has {', '.join(COLUMNS)})")
            rays = np.stack([table.column(c).to_numpy() for c in COLUMNS], axis=1) if table.num_rows else \
                np.zeros((0, 8), dtype=np.float32)
        return check_rays(rays)
    except (ValueError, TypeError, OSError) as e:
        if isinstance(e, RayError) and str(e).startswith(str(path)):
            raise
        raise RayError(f"{path}: {e}") from e


def morton_order(rays: np.ndarray) -> np.ndarray:
    """The permutation that puts a batch in a Morton (Z-curve) order of its origins and
    directions, each coordinate scaled to its range over the batch: the order
    `Bvh.intersect(order="coherent")` traces in (docs/coherent.md)."""
    rays = check_rays(rays)
    order = np.empty(len(rays), dtype=np.uint32)
    _core.morton_order(rays, order)
    return order


def make_rays(origins, directions, tmin=0.0, tmax=np.inf) -> np.ndarray:
    """Packs origins (n, 3), directions (n, 3) and segment limits into a ray batch."""
    o = np.asarray(origins, dtype=np.float32).reshape(-1, 3)
    d = np.asarray(directions, dtype=np.float32).reshape(-1, 3)
    if o.shape[0] == 1 and d.shape[0] > 1:
        o = np.broadcast_to(o, d.shape)
    if d.shape[0] == 1 and o.shape[0] > 1:
        d = np.broadcast_to(d, o.shape)
    if o.shape != d.shape:
        raise ValueError(f"origins {o.shape} and directions {d.shape} differ in length")
    rays = np.empty((o.shape[0], 8), dtype=np.float32)
    rays[:, 0:3] = o
    rays[:, 3] = tmin
    rays[:, 4:7] = d
    rays[:, 7] = tmax
    return rays


def _basis(direction, up=(0.0, 1.0, 0.0)):
    f = np.asarray(direction, dtype=np.float64)
    norm = np.linalg.norm(f)
    if not np.isfinite(norm) or norm == 0:
        raise ValueError(f"direction must be finite and non-zero, got {tuple(f)}")
    f = f / norm
    u = np.asarray(up, dtype=np.float64)
    if abs(np.dot(u / np.linalg.norm(u), f)) > 0.999:
        u = np.array([1.0, 0.0, 0.0]) if abs(f[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    r = np.cross(f, u)
    r /= np.linalg.norm(r)
    return f, r, np.cross(r, f)


def orthographic(bounds, direction, resolution: tuple[int, int]) -> np.ndarray:
    """A grid of parallel rays along `direction` covering the box `bounds` (2, 3), from outside it."""
    lo, hi = np.asarray(bounds, dtype=np.float64)
    f, r, u = _basis(direction)
    center, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2 * 1.001
    w, h = resolution
    s = (np.arange(w) + 0.5) / w * 2 - 1
    t = (np.arange(h) + 0.5) / h * 2 - 1
    ss, tt = np.meshgrid(s, -t)
    origins = center - f * radius * 1.01 + (ss.reshape(-1, 1) * r + tt.reshape(-1, 1) * u) * radius
    return make_rays(origins, f)


def framed_orthographic(points, direction, resolution: tuple[int, int]) -> np.ndarray:
    """Parallel rays along `direction` on a grid that frames the silhouette of `points` (n, 3)
    tightly, from a plane just in front of them: most rays of a closed mesh's vertices hit."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    f, r, u = _basis(direction)
    x, y, z = p @ r, p @ u, p @ f
    pad = 1e-3 * max(np.ptp(x), np.ptp(y), 1e-30)
    w, h = resolution
    s = x.min() + (np.arange(w) + 0.5) / w * np.ptp(x)
    t = y.max() - (np.arange(h) + 0.5) / h * np.ptp(y)
    ss, tt = np.meshgrid(s, t)
    origins = ss.reshape(-1, 1) * r + tt.reshape(-1, 1) * u + (z.min() - pad) * f
    return make_rays(origins, f)


def framed_perspective(points, resolution: tuple[int, int], direction=(-0.6, -0.35, -1.0)) -> np.ndarray:
    """Pinhole camera rays looking along `direction` from outside the bounding sphere of
    `points` (n, 3), over the image rectangle that frames their silhouette tightly."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    f, r, u = _basis(direction)
    center = (p.min(axis=0) + p.max(axis=0)) / 2
    radius = max(np.linalg.norm(p - center, axis=1).max(), 1e-30)
    eye = center - f * 2.5 * radius
    q = p - eye
    z = q @ f
    x, y = (q @ r) / z, (q @ u) / z
    w, h = resolution
    s = x.min() + (np.arange(w) + 0.5) / w * np.ptp(x)
    t = y.max() - (np.arange(h) + 0.5) / h * np.ptp(y)
    ss, tt = np.meshgrid(s, t)
    dirs = f + ss.reshape(-1, 1) * r + tt.reshape(-1, 1) * u
    return make_rays(eye, dirs / np.linalg.norm(dirs, axis=1, keepdims=True))


def perspective(eye, target, fov_deg: float, resolution: tuple[int, int], up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Pinhole camera rays, row by row from the top left, with a vertical field of view."""
    eye = np.asarray(eye, dtype=np.float64)
    f, r, u = _basis(np.asarray(target, dtype=np.float64) - eye, up)
    w, h = resolution
    if not 0 < fov_deg < 180:
        raise ValueError(f"fov_deg must be in (0, 180), got {fov_deg}")
    half = np.tan(np.radians(fov_deg) / 2)
    s = ((np.arange(w) + 0.5) / w * 2 - 1) * half * w / h
    t = ((np.arange(h) + 0.5) / h * 2 - 1) * half
    ss, tt = np.meshgrid(s, -t)
    dirs = f + ss.reshape(-1, 1) * r + tt.reshape(-1, 1) * u
    return make_rays(eye, dirs / np.linalg.norm(dirs, axis=1, keepdims=True))


def random_in_bounds(bounds, count: int, seed: int = 0) -> np.ndarray:
    """Rays from uniform points of the box `bounds` in uniform directions."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(bounds, dtype=np.float64)
    origins = lo + rng.random((count, 3)) * (hi - lo)
    dirs = rng.normal(size=(count, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return make_rays(origins, dirs)


def camera_for(bounds, resolution: tuple[int, int], direction=(-0.6, -0.35, -1.0), fov_deg: float = 40.0):
    """A perspective camera that frames the box `bounds`, looking along `direction`."""
    lo, hi = np.asarray(bounds, dtype=np.float64)
    center, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    f = np.asarray(direction, dtype=np.float64)
    f /= np.linalg.norm(f)
    distance = radius / np.sin(np.radians(fov_deg) / 2) * 1.05
    return perspective(center - f * distance, center, fov_deg, resolution)
