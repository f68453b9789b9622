"""The original program's behaviours, one switch each, for reproducing its published figures
and removing its approximations one at a time (docs/reproduction.md).

The builder's, the octree's and the probability's switches are in the core (build_bvh's
`paper_splits` and `paper_probability`, Scene's `paper_octree` and `compat="paper"`); this
module holds the names of all of them and what runs in Python: the original's ray caster and
its random soups, both drawn from std::mt19937 exactly as the original drew them.
"""

from __future__ import annotations

import numpy as np

# Each switch and what it turns on; builds.<name>.compat = "paper" turns on all of them.
SWITCHES = {
    "paper_protocol": "the scene's tracing rule: affinity |cos| > 0.99 (opposite directions too), any local hit "
                      "final, the whole ray traced again in the global BVH on a local miss",
    "paper_octree": "the top-level octree's voxels decide each local BVH's triangles (a vertex in a cell that "
                    "lists the area) and each ray's BVH (its origin's cell)",
    "paper_probability": "PAH's P as the original computed it: the box's silhouette projected without clipping, "
                         "the original's polygon overlap with the window, 0 with the eye in the box's slabs",
    "paper_splits": "the original's builder: bins - 2 planes over each node's box, triangles by vertex mean, "
                    "children costed as leaves, the root's first orientation only, its fallback axis rule",
    "paper_root_orientation": "(with paper_splits) the root tries only its first orientation, its P_father being "
                              "unbounded",
    "paper_fallback_axis": "(with paper_splits) the fallback splits the second-longest axis where the longest was "
                           "the one just tried (off: the longest axis that can be split)",
    "paper_planes": "(with paper_splits) bins - 2 planes over each node's box, not bins - 1 over its centres' bounds",
    "paper_leaf_rule": "split down to one triangle a leaf (always_split, max_triangles_per_leaf = 1)",
    "paper_cost_counting": "costs as the original counted them: no root box test, a BVH's cost averaged over "
                           "the rays that traversed it",
    "paper_rays": "the original's ray caster: std::mt19937 draws, plane rays from the rectangle, point rays "
                  "uniform in yaw and pitch from the near plane, all unbounded",
    "paper_random_scenes": "the random soups drawn from std::mt19937 as the original drew them (Random100 "
                           "first, then Random1000, from one stream)",
}


def mt19937_uniform(seed: int, count: int) -> np.ndarray:
    """`count` values of std::uniform_real_distribution<double>(0, 1) over std::mt19937(seed):
    each from two 32-bit draws, (low + high * 2^32) / 2^64 (RandomState's MT19937 is seeded as
    std::mt19937 is)."""
    words = np.random.RandomState(int(seed) & 0xFFFFFFFF).randint(0, 2**32, size=2 * count, dtype=np.uint64)
    words = words.astype(np.float64)
    return (words[0::2] + words[1::2] * 2.0**32) / 2.0**64


def _uniform(u: np.ndarray, lo, hi) -> np.ndarray:
    """uniform_real_distribution(lo, hi) from canonical values, rounded to float as the original."""
    return (u * (hi - lo) + lo).astype(np.float32)


def _frame(forward) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The original's right-handed frame about `forward`: right = cross(y, forward) (x for a
    vertical forward), up = cross(forward, right), all unit."""
    f = np.asarray(forward, dtype=np.float64)
    f = f / np.linalg.norm(f)
    vertical = f[0] == 0 and f[2] == 0
    r = np.array([1.0, 0.0, 0.0]) if vertical else np.cross([0.0, 1.0, 0.0], f)
    r = r / np.linalg.norm(r)
    u = np.cross(f, r)
    return r, u / np.linalg.norm(u), f


def paper_rays(area, count: int, seed: int) -> np.ndarray:
    """(count, 8) rays of the original's caster for `area`, from std::mt19937(seed) (see
    bvhlab.paper). Plane area: per ray a depth (drawn, unused), then x and y uniform over the
    rectangle; the ray starts on it along the area's direction. Point area: per ray yaw and
    pitch uniform over the fields of view, direction R_up(yaw) R_right(pitch) forward; the ray
    starts where it crosses the near plane. tmax is infinite."""
    from .rays import make_rays

    r, u, f = _frame(area.direction)
    if area.kind == "plane":
        w, h = area.size[0] / 2, area.size[1] / 2
        draws = mt19937_uniform(seed, 3 * count).reshape(count, 3)
        x = _uniform(draws[:, 1], -w, w).astype(np.float64)
        y = _uniform(draws[:, 2], -h, h).astype(np.float64)
        origins = np.asarray(area.center, dtype=np.float64) + x[:, None] * r + y[:, None] * u
        dirs = np.tile(f, (count, 1))
    else:
        hx, hy = np.radians(area.fov[0] / 2), np.radians(area.fov[1] / 2)
        draws = mt19937_uniform(seed, 2 * count).reshape(count, 2)
        yaw = _uniform(draws[:, 0], -hx, hx).astype(np.float64)
        pitch = _uniform(draws[:, 1], -hy, hy).astype(np.float64)
        # R_right(pitch) f = f cos p - u sin p; then R_up(yaw): f -> f cos y + r sin y.
        dirs = ((np.cos(pitch) * np.cos(yaw))[:, None] * f + (np.cos(pitch) * np.sin(yaw))[:, None] * r
                - np.sin(pitch)[:, None] * u)
        along = dirs @ f  # the near plane through eye + near f, normal f
        origins = np.asarray(area.eye, dtype=np.float64) + dirs * (area.near / along)[:, None]
    rays = make_rays(origins, dirs)
    rays[:, 7] = np.inf
    return rays


def paper_random_triangles(count: int, seed: int, skip: int, region, edge: float) -> np.ndarray:
    """(count, 3, 3) vertices of the original's random soup: from std::mt19937(seed), `skip`
    triangles drawn and dropped, then per triangle v0 uniform in the region (x, y, z),
    v1 = v0 + U[-edge, edge]^3 and v2 = v1 + U[-edge, edge]^3, in float."""
    total = skip + count
    draws = mt19937_uniform(seed, 9 * total).reshape(total, 3, 3)[skip:]
    lo, hi = np.asarray(region[0], dtype=np.float64), np.asarray(region[1], dtype=np.float64)
    v0 = _uniform(draws[:, 0], lo, hi)
    v1 = v0 + _uniform(draws[:, 1], -edge, edge)
    v2 = v1 + _uniform(draws[:, 2], -edge, edge)
    return np.stack([v0, v1, v2], axis=1).astype(np.float32)
