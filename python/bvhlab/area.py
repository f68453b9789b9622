"""Influence areas: declared ray distributions, their volumes, their rays, and the exact
probability that one of their rays meets a box."""

from __future__ import annotations

import numpy as np

from . import _core
from .boxes import check_boxes
from .errors import AreaError
from .mesh import Mesh
from .rays import make_rays
from .visibility import Visibility

DISTRIBUTIONS = _core.DISTRIBUTIONS


def _vec3(value, name: str) -> tuple[float, float, float]:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,):
        raise AreaError(f"{name} must be 3 numbers, got {value!r}")
    if not np.all(np.isfinite(v)):
        raise AreaError(f"{name} must be finite, got {tuple(v)}")
    return tuple(float(x) for x in v)


def _check_jitter(jitter_deg) -> None:
    """The cap of directions a ray may tilt into: 0 (none) to 90 degrees (a hemisphere)."""
    if isinstance(jitter_deg, bool) or not isinstance(jitter_deg, (int, float, np.integer, np.floating)):
        raise TypeError(f"jitter_deg must be a number of degrees, got {jitter_deg!r}")
    if not 0 <= jitter_deg <= 90:  # NaN fails too
        raise ValueError(f"jitter_deg must be in [0, 90] degrees, got {jitter_deg!r}")


def _cap(rng, axes: np.ndarray, max_deg: float) -> np.ndarray:
    """Unit vectors uniform on the spherical cap of angular radius max_deg around each row of axes."""
    n = len(axes)
    cos_t = 1 - rng.random(n) * (1 - np.cos(np.radians(max_deg)))
    sin_t = np.sqrt(np.maximum(0, 1 - cos_t**2))
    phi = rng.random(n) * 2 * np.pi
    helper = np.where(np.abs(axes[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    a = np.cross(axes, helper)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(axes, a)
    return cos_t[:, None] * axes + sin_t[:, None] * (np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b)


class InfluenceArea:
    """What plane and point areas share: the volume, containment, probabilities, selection."""

    _core: _core.InfluenceArea
    kind: str
    _fields: tuple[str, ...]

    def spec(self) -> dict:
        """The area as plain values: {"kind": ..., and the constructor's arguments}, the form an
        experiment file's `area` table takes; `area_from_spec` makes the same area again."""
        return {"kind": self.kind, **{k: (list(v) if isinstance(v, tuple) else v)
                                      for k in self._fields for v in [getattr(self, k)]}}

    def __reduce__(self):
        return area_from_spec, (self.spec(),)

    @property
    def corners(self) -> np.ndarray:
        """(8, 3) corners of the volume; bit 0 of the index: right, bit 1: up, bit 2: far."""
        return np.asarray(self._core.corners)

    @property
    def planes(self) -> np.ndarray:
        """(6, 4) rows (nx, ny, nz, d): the volume is where n . p <= d for every row."""
        return np.asarray(self._core.planes)

    @property
    def frame(self) -> dict[str, np.ndarray]:
        origin, right, up, forward = np.asarray(self._core.frame)
        return {"origin": origin, "right": right, "up": up, "forward": forward}

    @property
    def window(self) -> np.ndarray:
        """(4, 2) corners of the window in window coordinates, counter-clockwise."""
        w, h = self._core.half_width, self._core.half_height
        return np.array([[-w, -h], [w, -h], [w, h], [-w, h]])

    def contains(self, points, slack: float = 0.0) -> np.ndarray:
        """Whether each point (n, 3) lies in the closed volume (or within `slack` of each of its
        planes)."""
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float32)))
        out = np.empty(len(p), dtype=bool)
        self._core.contains(p, float(slack), out)
        return out if np.ndim(points) > 1 else bool(out[0])

    def direction_at(self, points) -> np.ndarray:
        p = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=np.float32)))
        out = np.empty_like(p)
        self._core.direction_at(p, out)
        return out

    def probability(self, box_min, box_max):
        """The exact share of this area's ray segments that meet the box (or each of k boxes)."""
        lo, hi, single = check_boxes(box_min, box_max)
        out = np.empty(len(lo))
        self._core.probability(lo, hi, out)
        return float(out[0]) if single else out

    def visibility(self, target, resolution: int = 256, threads: int | None = None):
        """How far the area's rays get before their first hit, on a resolution x resolution
        raster of its window, traced through `target` (a Bvh of the mesh, or the Mesh): a
        bvhlab.visibility.Visibility, whose reach(box) is P_reach and which Bvh.cost(area,
        query="closest") takes."""
        return Visibility(self, target, resolution, threads)

    def projected_polygon(self, box_min, box_max, culled: bool = True) -> np.ndarray:
        """(m, 2) window-coordinate polygon of the box's part within the volume's depth range
        (clipped to the window when culled), counter-clockwise."""
        lo, hi, _ = check_boxes(box_min, box_max)
        return np.asarray(self._core.projected_polygon(lo[0], hi[0], culled)).reshape(-1, 2)

    def measure(self, polygon) -> float:
        """The share of the rays through a window-coordinate polygon."""
        return self._core.measure(np.asarray(polygon, dtype=np.float64).reshape(-1, 2).tolist())

    def meets_box(self, box_min, box_max) -> bool:
        """Whether the volume meets the box (touching counts)."""
        lo, hi, _ = check_boxes(box_min, box_max)
        return bool(self._core.meets_box(lo[0], hi[0]))

    def select_triangles(self, mesh: Mesh) -> np.ndarray:
        """Indices of the triangles that meet the volume (separating axes; touching counts)."""
        out = np.empty(mesh.triangle_count, dtype=bool)
        self._core.meets(mesh.vertices, mesh.faces, out)
        return np.flatnonzero(out)

    def _exit(self, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
        """Distance along each ray to where it leaves the volume."""
        planes = self.planes
        nd = dirs @ planes[:, :3].T
        gap = planes[:, 3][None, :] - origins @ planes[:, :3].T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(nd > 0, gap / nd, np.inf)
        return np.maximum(t.min(axis=1), 0.0)


class PlaneArea(InfluenceArea):
    """Parallel rays: from uniform points of a rectangle (centre, size = (w, h), perpendicular to
    `direction`) along `direction` to `depth`. The volume is the swept box (an OBB).

    >>> area = PlaneArea(center=(0, 0, 5), direction=(0, 0, -1), size=(2, 2), depth=10)
    >>> rays = area.sample_rays(1000, seed=1)
    """

    kind = "plane"
    _fields = ("center", "direction", "size", "depth", "up")

    def __init__(self, center, direction, size=(1.0, 1.0), depth: float = 1.0, up=(0.0, 1.0, 0.0)):
        size = np.asarray(size, dtype=np.float64).reshape(-1)
        if size.shape != (2,):
            raise AreaError(f"size must be (width, height), got {size.tolist()}")
        self.center, self.direction, self.up = _vec3(center, "center"), _vec3(direction, "direction"), _vec3(up, "up")
        self.size, self.depth = (float(size[0]), float(size[1])), float(depth)
        self._core = _core.PlaneArea(self.center, self.direction, self.size[0], self.size[1], self.depth, self.up)

    def __repr__(self) -> str:
        return f"PlaneArea(center={self.center}, direction={self.direction}, size={self.size}, depth={self.depth})"

    def sample_rays(self, n: int, seed: int = 0, jitter_deg: float = 0.0) -> np.ndarray:
        """(n, 8) rays distributed as declared: uniform origins on the rectangle, the area's
        direction (tilted by up to jitter_deg, uniformly over the cap), cut to the volume."""
        _check_jitter(jitter_deg)
        rng = np.random.default_rng(seed)
        f = self.frame
        w, h = self.size
        x = (rng.random(n) - 0.5) * w
        y = (rng.random(n) - 0.5) * h
        origins = f["origin"] + x[:, None] * f["right"] + y[:, None] * f["up"]
        dirs = np.tile(f["forward"], (n, 1))
        if jitter_deg > 0:
            dirs = _cap(rng, dirs, jitter_deg)
            tmax = self._exit(origins, dirs)
        else:
            tmax = np.full(n, self.depth)
        rays = make_rays(origins, dirs)
        rays[:, 7] = tmax
        return rays


class PointArea(InfluenceArea):
    """Radial rays from `eye` through a window of fields of view `fov = (h_deg, v_deg)` around
    `direction`, cut to [near, far] along it. `distribution`: "image" (uniform over the image
    rectangle, a pinhole camera), "solid_angle", or "angles" (uniform in yaw and pitch).

    >>> area = PointArea(eye=(0, 0, 5), direction=(0, 0, -1), fov=(40, 30), near=1, far=10)
    """

    kind = "point"
    _fields = ("eye", "direction", "fov", "near", "far", "up", "distribution")

    def __init__(self, eye, direction, fov=(60.0, 45.0), near: float = 0.1, far: float = 100.0,
                 up=(0.0, 1.0, 0.0), distribution: str = "image"):
        fov = np.asarray(fov, dtype=np.float64).reshape(-1)
        if fov.shape != (2,):
            raise AreaError(f"fov must be (horizontal, vertical) degrees, got {fov.tolist()}")
        if distribution not in DISTRIBUTIONS:
            raise AreaError(f"unknown distribution '{distribution}' (expected one of {', '.join(DISTRIBUTIONS)})")
        self.eye, self.direction, self.up = _vec3(eye, "eye"), _vec3(direction, "direction"), _vec3(up, "up")
        self.fov = (float(fov[0]), float(fov[1]))
        self.near, self.far, self.distribution = float(near), float(far), distribution
        self._core = _core.PointArea(self.eye, self.direction, self.fov[0], self.fov[1], self.near, self.far, self.up,
                                     distribution)

    def __repr__(self) -> str:
        return (f"PointArea(eye={self.eye}, direction={self.direction}, fov={self.fov}, near={self.near}, "
                f"far={self.far}, distribution='{self.distribution}')")

    def _local_directions(self, rng, n: int) -> np.ndarray:
        fh, fv = np.radians(self.fov)
        tx, ty = np.tan(fh / 2), np.tan(fv / 2)
        if self.distribution == "image":
            d = np.stack([(rng.random(n) * 2 - 1) * tx, (rng.random(n) * 2 - 1) * ty, np.ones(n)], axis=1)
        elif self.distribution == "angles":
            yaw, pitch = (rng.random(n) - 0.5) * fh, (rng.random(n) - 0.5) * fv
            d = np.stack([np.cos(pitch) * np.sin(yaw), np.sin(pitch), np.cos(pitch) * np.cos(yaw)], axis=1)
        else:  # solid_angle: uniform on the cap around the window's corners, kept inside the window
            cap = np.degrees(np.arctan(np.hypot(tx, ty)))
            parts, have = [], 0
            while have < n:
                c = _cap(rng, np.tile([0.0, 0.0, 1.0], (2 * (n - have) + 16, 1)), cap)
                c = c[(np.abs(c[:, 0]) <= tx * c[:, 2]) & (np.abs(c[:, 1]) <= ty * c[:, 2])]
                parts.append(c)
                have += len(c)
            d = np.concatenate(parts)[:n]
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    def sample_rays(self, n: int, seed: int = 0, jitter_deg: float = 0.0) -> np.ndarray:
        """(n, 8) rays distributed as declared, each from where it crosses the near plane to
        where it crosses the far plane; jitter_deg tilts each direction by up to that angle
        (uniformly over the cap) and cuts the ray to the volume."""
        _check_jitter(jitter_deg)
        rng = np.random.default_rng(seed)
        f = self.frame
        local = self._local_directions(rng, n)
        dirs = local[:, :1] * f["right"] + local[:, 1:2] * f["up"] + local[:, 2:3] * f["forward"]
        origins = f["origin"] + dirs * (self.near / local[:, 2:3])
        if jitter_deg > 0:
            dirs = _cap(rng, dirs, jitter_deg)
            tmax = self._exit(origins, dirs)
        else:
            tmax = (self.far - self.near) / local[:, 2]
        rays = make_rays(origins, dirs)
        rays[:, 7] = tmax
        return rays


def area_from_spec(spec: dict) -> InfluenceArea:
    """The area an `InfluenceArea.spec()` (or an experiment file's checked `area` table) describes."""
    args = {k: v for k, v in spec.items() if k != "kind"}
    return PlaneArea(**args) if spec["kind"] == "plane" else PointArea(**args)
