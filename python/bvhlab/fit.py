"""Influence areas found from rays: `fit_areas` finds the clusters of a batch that share a
direction (a plane area) or pass through one point (a point area: rays from a camera's eye or
a light, or through it from a near plane), fits each cluster's tightest area, and says which
rays each area covers. Rays that fit no area are left to the global BVH."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _core
from .area import DISTRIBUTIONS, InfluenceArea, PlaneArea, PointArea
from .errors import ParameterError, RayError
from .rays import check_rays

DIRECTION_CELLS = 96  # per side of the octahedral grid of directions (cells of about 2 degrees)
PENCIL_TRIALS = 128  # rays tried as members of a pencil through a point
PENCIL_SEARCH = 12_000  # rays a trial compares with (then every ray is tested against the point)
PENCIL_PATIENCE = 24  # trials without a larger pencil after one is found
MAX_HALF_ANGLE_DEG = 80  # a point area's half field of view at most (its window stays finite)


@dataclass
class FittedAreas:
    """What `fit_areas` found: `areas` (largest first) and, per ray of the batch, the index of
    the area that covers it (`assignment`; -1: none, the global BVH's)."""

    areas: list[InfluenceArea]
    assignment: np.ndarray

    def covered(self, area: int) -> np.ndarray:
        """Indices of the rays the area covers."""
        return np.flatnonzero(self.assignment == area)

    @property
    def shares(self) -> list[float]:
        n = max(len(self.assignment), 1)
        return [float((self.assignment == i).sum()) / n for i in range(len(self.areas))]

    def table(self):
        """A DataFrame: per area its kind, share of the rays and parameters."""
        import pandas as pd

        return pd.DataFrame([dict(area=i, kind=a.kind, share=s, rays=int((self.assignment == i).sum()), spec=a.spec())
                             for i, (a, s) in enumerate(zip(self.areas, self.shares, strict=True))])

    def __iter__(self):
        """(area, covered ray indices, share) per area."""
        return iter([(a, self.covered(i), s) for i, (a, s) in enumerate(zip(self.areas, self.shares, strict=True))])

    def __len__(self) -> int:
        return len(self.areas)


def _check(rays, max_areas, affinity_deg, min_share, sample):
    rays = check_rays(rays)
    if len(rays) == 0:
        raise RayError("fit_areas: no rays to fit")
    finite = np.isfinite(rays[:, :7]).all(axis=1)
    zero = ~(rays[:, 4:7] != 0).any(axis=1)
    bad = ~finite | zero
    if bad.any():
        i = int(np.argmax(bad))
        raise RayError(f"ray {i}: {'direction is zero' if zero[i] else 'not finite'} ({rays[i].tolist()})")
    for name, value, lo in (("max_areas", max_areas, 1), ("sample", sample, 100)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
            raise ParameterError(f"{name} must be an integer >= {lo}, got {value!r}")
    if not 0 < affinity_deg < 90:
        raise ParameterError(f"affinity_deg must be in (0, 90) degrees, got {affinity_deg!r}")
    if not 0 < min_share <= 1:
        raise ParameterError(f"min_share must be in (0, 1], got {min_share!r}")
    return rays


def _octahedral_cell(d: np.ndarray, cells: int) -> np.ndarray:
    """A cell index of each unit direction on a cells x cells octahedral map of the sphere."""
    a = d / np.abs(d).sum(axis=1, keepdims=True)
    x, y = a[:, 0], a[:, 1]
    lower = a[:, 2] < 0
    fx = np.where(lower, (1 - np.abs(y)) * np.sign(x + (x == 0)), x)
    fy = np.where(lower, (1 - np.abs(x)) * np.sign(y + (y == 0)), y)
    i = np.clip(((fx + 1) / 2 * cells).astype(np.int64), 0, cells - 1)
    j = np.clip(((fy + 1) / 2 * cells).astype(np.int64), 0, cells - 1)
    return i * cells + j


def _parallel_cluster(d: np.ndarray, cos_affinity: float) -> np.ndarray:
    """Members of the densest bundle of parallel rays: the fullest direction cell, refined to
    the rays within the affinity of their mean direction."""
    cells = _octahedral_cell(d, DIRECTION_CELLS)
    counts = np.bincount(cells, minlength=DIRECTION_CELLS * DIRECTION_CELLS)
    members = cells == int(np.argmax(counts))
    for _ in range(3):
        axis = d[members].mean(axis=0)
        axis /= np.linalg.norm(axis)
        members = d @ axis >= cos_affinity
    return members


def _point_through(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The least-squares point nearest every line o + t d (d unit)."""
    eye = np.eye(3)
    m = eye * len(d) - d.T @ d
    b = o.sum(axis=0) - d.T @ (d * o).sum(axis=1)
    return np.linalg.lstsq(m, b, rcond=None)[0]


def _through(point, o, d, tolerance):
    """The rays whose line passes within `tolerance` of `point` and that travel away from it."""
    v = o - point
    along = np.einsum("ij,ij->i", v, d)
    off2 = np.einsum("ij,ij->i", v, v) - along * along
    return (off2 <= tolerance * tolerance) & (along >= -tolerance)


def _pencil_cluster(o, d, tolerance, rng):
    """Members of the largest pencil of rays through one point: rays that start at one point
    (a camera, a light), or whose lines meet in one (rays sampled on a near plane)."""
    best = np.zeros(len(o), dtype=bool)
    # Rays that start at one point: the fullest cell of their origins.
    key = np.round(o / max(tolerance, 1e-300)).astype(np.int64)
    key = (key[:, 0] * 73856093) ^ (key[:, 1] * 19349663) ^ (key[:, 2] * 83492791)  # a hash of the cell
    values, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    if counts.max() > 1:
        start = inverse == int(np.argmax(counts))
        best = _through(o[start].mean(axis=0), o, d, tolerance)
    # Lines that meet: for a trial ray, where each line of a subset comes nearest to it; a
    # pencil's members all come nearest at its point.
    search = rng.choice(len(o), size=min(PENCIL_SEARCH, len(o)), replace=False)
    so, sd = o[search], d[search]
    step = max(tolerance, 1e-300)
    idle = 0
    for r in search[:PENCIL_TRIALS]:
        if best[r]:
            continue  # its pencil is found already
        if best.any() and idle >= PENCIL_PATIENCE:
            break
        idle += 1
        w = so - o[r]
        b = sd @ d[r]
        denominator = 1 - b * b
        usable = denominator > 1e-6
        wr, wd = w @ d[r], np.einsum("ij,ij->i", w, sd)
        safe = np.where(usable, denominator, 1)
        s, t = (wr - b * wd) / safe, (b * wr - wd) / safe
        g = w + t[:, None] * sd - s[:, None] * d[r]
        close = usable & (np.einsum("ij,ij->i", g, g) <= tolerance * tolerance)
        if close.sum() < 2:
            continue
        values, counts = np.unique(np.round(s[close] / step).astype(np.int64), return_counts=True)
        if counts.max() < 2 or counts.max() * len(o) / len(so) <= best.sum():
            continue
        members = _through(o[r] + values[int(np.argmax(counts))] * step * d[r], o, d, tolerance)
        if members.sum() > best.sum():
            best, idle = members, 0
    if best.sum() >= 3:  # refine the point on every member, then take everything through it
        best = _through(_point_through(o[best], d[best]), o, d, tolerance)
    return best


def _lengths(rays: np.ndarray, d: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Each segment's end distance along its unit direction, cut to the bounds."""
    scale = np.linalg.norm(rays[:, 4:7], axis=1)
    tmax = rays[:, 7].astype(np.float64) * scale
    o = rays[:, :3].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = (bounds[0] - o) / d, (bounds[1] - o) / d
    leave = np.nanmin(np.where(np.isnan(t0), np.inf, np.maximum(t0, t1)), axis=1)
    return np.minimum(tmax, np.maximum(leave, 0))


def _up_for(direction) -> tuple[float, float, float]:
    return (0.0, 1.0, 0.0) if abs(direction[1]) < 0.9 else (1.0, 0.0, 0.0)


def _core_of(values: np.ndarray, pad: float) -> np.ndarray:
    """The values within 4 median absolute deviations of their median (stray members of a
    cluster, such as random rays that happen to share its direction, fall outside)."""
    median = np.median(values)
    spread = np.median(np.abs(values - median))
    return np.abs(values - median) <= 4 * spread + pad


def _fit_plane(o, d, lengths, pad) -> PlaneArea:
    direction = d.mean(axis=0)
    direction /= np.linalg.norm(direction)
    up = _up_for(direction)
    f = PlaneArea(center=(0, 0, 0), direction=direction, size=(1, 1), depth=1, up=up).frame
    x, y, z = o @ f["right"], o @ f["up"], o @ f["forward"]
    keep = _core_of(x, pad) & _core_of(y, pad) & _core_of(z, pad)
    x, y, z, d, lengths = x[keep], y[keep], z[keep], d[keep], lengths[keep]
    z0 = z.min() - pad
    size = (max(np.ptp(x) + 2 * pad, pad), max(np.ptp(y) + 2 * pad, pad))
    centre = ((x.max() + x.min()) / 2) * f["right"] + ((y.max() + y.min()) / 2) * f["up"] + z0 * f["forward"]
    depth = max(float((z + lengths * (d @ f["forward"])).max() - z0), 2 * pad)
    return PlaneArea(center=centre, direction=direction, size=size, depth=depth, up=up)


def _ks_uniform(values: np.ndarray, lo: float, hi: float) -> float:
    """Kolmogorov-Smirnov distance of the values from the uniform distribution on [lo, hi]."""
    x = np.sort((values - lo) / max(hi - lo, 1e-300))
    n = len(x)
    return float(max((np.arange(1, n + 1) / n - x).max(), (x - np.arange(n) / n).max()))


def _ks(values: np.ndarray, grid: np.ndarray, cdf: np.ndarray) -> float:
    observed = np.searchsorted(np.sort(values), grid) / len(values)
    return float(np.abs(cdf - observed).max())


def _distribution(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> str:
    """Which of the point areas' distributions unit directions (x right, y up, z forward)
    follow best: the smallest Kolmogorov-Smirnov distance of their two coordinates from that
    distribution's (image: uniform in x/z and y/z; angles: uniform in yaw and pitch; solid
    angle: density (1 + u^2 + v^2)^-3/2 over the image rectangle)."""
    u, v = x / z, y / z
    tx, ty = float(np.abs(u).max()), float(np.abs(v).max())
    yaw, pitch = np.arctan2(x, z), np.arcsin(np.clip(y, -1, 1))
    a, b = float(np.abs(yaw).max()), float(np.abs(pitch).max())
    gu, gv = np.linspace(-tx, tx, 257), np.linspace(-ty, ty, 257)
    density = (1 + gu[:, None] ** 2 + gv[None, :] ** 2) ** -1.5
    cu, cv = np.cumsum(density.sum(axis=1)), np.cumsum(density.sum(axis=0))
    distance = {
        "image": max(_ks_uniform(u, -tx, tx), _ks_uniform(v, -ty, ty)),
        "angles": max(_ks_uniform(yaw, -a, a), _ks_uniform(pitch, -b, b)),
        "solid_angle": max(_ks(u, gu, (cu - cu[0]) / (cu[-1] - cu[0])), _ks(v, gv, (cv - cv[0]) / (cv[-1] - cv[0]))),
    }
    return min(DISTRIBUTIONS, key=lambda name: distance[name])


def _fit_point(o, d, lengths, eye, pad) -> PointArea | None:
    direction = d.mean(axis=0)
    direction /= np.linalg.norm(direction)
    up = _up_for(direction)
    f = PointArea(eye=eye, direction=direction, fov=(10, 10), near=1, far=2, up=up).frame
    z = d @ f["forward"]
    keep = z > np.cos(np.radians(MAX_HALF_ANGLE_DEG))
    if keep.sum() < 3:
        return None
    u, v = (d[keep] @ f["right"]) / z[keep], (d[keep] @ f["up"]) / z[keep]
    tx, ty = float(np.abs(u).max()) * (1 + 1e-6) + 1e-9, float(np.abs(v).max()) * (1 + 1e-6) + 1e-9
    depth_start = (o[keep] - eye) @ f["forward"]
    depth_end = depth_start + lengths[keep] * z[keep]
    near = max(float(depth_start.min()) * (1 - 1e-6) - pad, pad)
    far = max(float(depth_end.max()), near * 1.001 + pad)
    e = d[keep]
    distribution = _distribution(e @ f["right"], e @ f["up"], z[keep])
    if distribution == "angles":  # the ranges of yaw and pitch
        pitch = np.arcsin(np.clip(e @ f["up"], -1, 1))
        fov = (2 * np.degrees(np.arctan(tx)), 2 * np.degrees(np.abs(pitch).max()) * (1 + 1e-6) + 1e-7)
    else:
        fov = (2 * np.degrees(np.arctan(tx)), 2 * np.degrees(np.arctan(ty)))
    return PointArea(eye=eye, direction=direction, fov=fov, near=near, far=far, up=up, distribution=distribution)


def unit_directions(rays: np.ndarray) -> np.ndarray:
    d = rays[:, 4:7].astype(np.float64)
    d /= np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
    return d


def covers(area: InfluenceArea, rays: np.ndarray, affinity_deg: float, tolerance: float) -> np.ndarray:
    """Which rays the area covers, by the rule a scene applies (InfluenceArea::covers in the
    core): origin in the volume (within the tolerance) and direction within the affinity of the
    area's there, or, for a point area, origin at the eye and direction in the frustum."""
    rays = np.ascontiguousarray(rays, dtype=np.float32)
    first = np.empty(len(rays), dtype=np.int32)
    _core.first_covering([area._core], rays, float(np.cos(np.radians(affinity_deg))), float(tolerance), first)
    return first == 0


def fit_areas(rays: np.ndarray, max_areas: int = 8, affinity_deg: float = 5.0, min_share: float = 0.01,
              sample: int = 100_000, seed: int = 0, bounds=None) -> FittedAreas:
    """Finds up to `max_areas` influence areas that cover the batch's predictable rays.

    Clusters are found on a sample of at most `sample` rays (deterministic for `seed`), the
    largest first: bundles of rays whose directions agree within `affinity_deg` become plane
    areas (the window: the tightest rectangle around their origins, across their common
    direction; the depth: as far as they reach), and pencils of rays through one point
    become point areas (the eye: the point their lines meet; the direction: their mean; the
    fields of view, near and far: the tightest that hold them; the distribution, image, solid
    angle or yaw and pitch, that their directions follow). A cluster smaller than `min_share`
    of the sample ends the search. Every ray of the batch is then assigned to the first area
    that covers it (as `Scene.trace` decides affinity). `bounds` ((2, 3), the mesh's) cut
    segments that run to infinity; without it they are cut to the rays' own extent.

    >>> fitted = fit_areas(rays, max_areas=4)                  # doctest: +SKIP
    >>> scene = bvhlab.Scene(mesh, fitted.areas)              # doctest: +SKIP
    """
    rays = _check(rays, max_areas, affinity_deg, min_share, sample)
    rng = np.random.default_rng(seed)
    n = len(rays)
    picked = np.sort(rng.choice(n, size=min(n, sample), replace=False)) if n > sample else np.arange(n)
    part = rays[picked]
    o = part[:, :3].astype(np.float64)
    d = unit_directions(part)
    lo, hi = o.min(axis=0), o.max(axis=0)
    if bounds is not None:
        bounds = np.asarray(bounds, dtype=np.float64).reshape(2, 3)
        lo, hi = np.minimum(lo, bounds[0]), np.maximum(hi, bounds[1])
    scale = float(np.linalg.norm(hi - lo)) + float(np.abs(np.concatenate([lo, hi])).max()) or 1.0
    extent = np.stack([lo - 0.05 * scale, hi + 0.05 * scale])
    lengths = _lengths(part, d, extent)
    line_tolerance = 2e-5 * scale  # float32 origins sampled on a near plane meet the eye within this
    pad = 1e-5 * scale
    tolerance = _core.SCENE_TOLERANCE * scale  # a scene's, for a mesh of this extent
    cos_affinity = np.cos(np.radians(affinity_deg))
    left = np.ones(len(part), dtype=bool)
    areas = []
    while len(areas) < max_areas and left.sum() >= max(3, min_share * len(part)):
        idx = np.flatnonzero(left)
        bundle = _parallel_cluster(d[idx], cos_affinity)
        pencil = _pencil_cluster(o[idx], d[idx], line_tolerance, rng)
        # A pencil through a far point looks parallel: prefer the bundle only when it holds more.
        use_pencil = pencil.sum() >= bundle.sum() * 0.9
        members = idx[pencil if use_pencil else bundle]
        if len(members) < max(3, min_share * len(part)):
            break
        area = (_fit_point(o[members], d[members], lengths[members], _point_through(o[members], d[members]), pad)
                if use_pencil else _fit_plane(o[members], d[members], lengths[members], pad))
        if area is None:
            break
        got = covers(area, part[idx], affinity_deg, tolerance)
        if got.sum() < max(3, min_share * len(part)):
            break
        areas.append(area)
        left[idx[got]] = False
    assignment = np.empty(n, dtype=np.int32)
    _core.first_covering([a._core for a in areas], np.ascontiguousarray(rays, dtype=np.float32),
                         float(cos_affinity), float(tolerance), assignment)
    return FittedAreas(areas, assignment)
