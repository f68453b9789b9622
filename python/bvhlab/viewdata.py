"""What the web viewer reads: per case and build the BVH levels with their hit probabilities and
costs, the top-level index cells, a sample of the rays as segments, heat maps of per-ray cost
over the area's window and the area's visibility (first-hit depth) over it; per scene the mesh
as GLB. `bvhlab run` writes it into
`<out>/viewer/` (manifest.json and little-endian float32 tables); `bvhlab view` serves it.

Every table is a flat float32 array of `columns` per row; the columns are listed in the
manifest, so the page never guesses a layout."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from .mesh import Mesh

FORMAT = 1
VIEW_DEPTH = 12  # BVH levels written per tree (root = level 0)
RAY_SAMPLE = 1500  # rays drawn as segments per case and build
HEAT_BINS = 32  # heat-map cells per side of the window
VISIBILITY_BINS = 64  # visibility cells per side of the window
MAX_CELLS = 200_000  # top-level cells written (those listing areas first)

NODE_COLUMNS = ["lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "triangles", "depth", "left", "right",
                "p", "cost", "p_sa", "cost_sa"]
CELL_COLUMNS = ["lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z", "listed", "certain"]
RAY_COLUMNS = ["x0", "y0", "z0", "x1", "y1", "z1", "closest_cost", "all_hits_cost", "hit", "local"]


def _subtree_costs(first, count, interior, levels, p, c_box, c_tri):
    """Expected all-hits cost below each node for a ray that meets its box (its own box test not
    counted): C_tri |leaf| at a leaf, 2 C_box + sum P(child) cost(child) / P(node) above; NaN where
    P(node) is 0 (no ray of the distribution gets there)."""
    cost = np.where(interior, 0.0, c_tri * count.astype(np.float64))
    for level in levels[::-1]:  # children before parents
        i = level[interior[level]]
        left, right = first[i], first[i] + 1
        below = p[left] * np.nan_to_num(cost[left]) + p[right] * np.nan_to_num(cost[right])
        with np.errstate(invalid="ignore", divide="ignore"):
            cost[i] = np.where(p[i] > 0, 2 * c_box + below / p[i], np.nan)
    return cost


def node_table(bvh, area, max_depth: int = VIEW_DEPTH) -> tuple[np.ndarray, list[int]]:
    """(rows, level offsets): the nodes of `bvh` down to `max_depth`, level by level, as rows of
    NODE_COLUMNS. `triangles` counts the subtree's triangles; `left` / `right` index rows (-1 at
    a leaf, -2 where the children lie below max_depth); `p` is the area's exact hit probability
    and `cost` the expected all-hits cost below the node for the area's rays that reach it;
    `p_sa` and `cost_sa` are the same under SAH's SA(node) / SA(root).
    So P(root) (C_box + cost(root)) is bvh.cost(area, tree="binary")."""
    nodes = bvh.nodes()
    n = len(nodes)
    if n == 0:
        return np.zeros((0, len(NODE_COLUMNS)), dtype=np.float32), [0]
    first = nodes["first"].astype(np.int64)
    count = nodes["count"].astype(np.int64)
    interior = count == 0
    interior[1] = False  # padding
    depth = np.full(n, -1, dtype=np.int64)
    depth[0] = 0
    levels, frontier, d = [], np.array([0]), 0
    while frontier.size:
        levels.append(frontier)
        inner = frontier[interior[frontier]]
        frontier = np.concatenate([first[inner], first[inner] + 1])
        d += 1
        depth[frontier] = d
    order = np.concatenate(levels)
    lo, hi = nodes["lo"].astype(np.float64), nodes["hi"].astype(np.float64)
    real = depth >= 0
    p = np.zeros(n)
    p[real] = area.probability(nodes["lo"][real], nodes["hi"][real])
    ext = np.maximum(hi - lo, 0)
    sa = ext[:, 0] * ext[:, 1] + ext[:, 1] * ext[:, 2] + ext[:, 2] * ext[:, 0]
    p_sa = np.where(real, sa / sa[0] if sa[0] > 0 else 1.0, 0.0)
    cost = _subtree_costs(first, count, interior, levels, p, bvh.c_box, bvh.c_tri)
    cost_sa = _subtree_costs(first, count, interior, levels, p_sa, bvh.c_box, bvh.c_tri)
    tris = count.copy()
    for level in levels[::-1]:
        i = level[interior[level]]
        tris[i] = tris[first[i]] + tris[first[i] + 1]

    keep = order[depth[order] <= max_depth]  # level by level already
    row = np.full(n, -1, dtype=np.int64)
    row[keep] = np.arange(len(keep))
    left = np.where(interior[keep], row[np.where(interior[keep], first[keep], 0)], -1)
    right = np.where(interior[keep], row[np.where(interior[keep], first[keep] + 1, 0)], -1)
    left = np.where(interior[keep] & (left < 0), -2, left)
    right = np.where(interior[keep] & (right < 0), -2, right)
    table = np.column_stack([lo[keep], hi[keep], tris[keep], depth[keep], left, right, p[keep], cost[keep],
                             p_sa[keep], cost_sa[keep]]).astype(np.float32)
    levels = np.searchsorted(depth[keep], np.arange(depth[keep].max() + 2)).tolist()
    return table, levels


def window_corners(area) -> np.ndarray:
    """(4, 3) world corners of the area's window, counter-clockwise from (-w, -h): the rectangle
    of a plane area, the near face of a point area's frustum."""
    f = area.frame
    corners = area.window
    if area.kind == "plane":
        return f["origin"] + corners[:, :1] * f["right"] + corners[:, 1:] * f["up"]
    return f["origin"] + area.near * (f["forward"] + corners[:, :1] * f["right"] + corners[:, 1:] * f["up"])


def _clip_to_box(origins, dirs, tmin, tmax, lo, hi):
    """tmax cut to where each ray leaves the box lo..hi (no cut when it never enters)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        t0, t1 = (lo - origins) * inv, (hi - origins) * inv
    far = np.nanmin(np.maximum(t0, t1), axis=1)
    return np.minimum(tmax, np.where(np.isfinite(far) & (far > tmin), far, tmin))


def ray_table(rays: np.ndarray, closest, allhits, bounds, count: int = RAY_SAMPLE, seed: int = 0) -> np.ndarray:
    """A sample of the rays as segments (rows of RAY_COLUMNS): from tmin to the closest hit, or
    to tmax cut to the scene's bounds on a miss; costs measured through the scene (local, lookup
    excluded, and fallback); `local` 1 when resolved without the global BVH."""
    n = len(rays)
    pick = np.sort(np.random.default_rng(seed).choice(n, size=min(count, n), replace=False))
    r = rays[pick].astype(np.float64)
    o, d, tmin, tmax = r[:, 0:3], r[:, 4:7], r[:, 3], r[:, 7]
    lo, hi = (np.asarray(b, dtype=np.float64) for b in bounds)
    pad = 0.05 * np.linalg.norm(hi - lo)
    t_end = np.where(closest.hit[pick], closest.t[pick], _clip_to_box(o, d, tmin, tmax, lo - pad, hi + pad))
    return np.column_stack([o + d * tmin[:, None], o + d * t_end[:, None],
                            closest.local_cost[pick] + closest.fallback_cost[pick],
                            allhits.local_cost[pick] + allhits.fallback_cost[pick],
                            closest.hit[pick], closest.resolved_locally[pick]]).astype(np.float32)


def heat_grid(area, window: np.ndarray, cost: np.ndarray, bins: int = HEAT_BINS) -> list:
    """Mean cost per cell of a bins x bins grid over the window (row 0 at -h; None where no ray
    crosses), from the rays' window coordinates."""
    w, h = area.window[2]
    ix = np.clip(((window[:, 0] + w) / (2 * w) * bins).astype(np.int64), 0, bins - 1)
    iy = np.clip(((window[:, 1] + h) / (2 * h) * bins).astype(np.int64), 0, bins - 1)
    cell = iy * bins + ix
    total = np.bincount(cell, weights=cost, minlength=bins * bins)
    seen = np.bincount(cell, minlength=bins * bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / seen
    return [None if s == 0 else round(float(m), 4) for m, s in zip(mean, seen, strict=True)]


def visibility_grid(area, bvh, bins: int = VISIBILITY_BINS) -> list:
    """The area's visibility through `bvh` on a bins x bins raster of the window (row 0 at -h,
    as heat_grid's): each cell ray's first-hit t, None where it hits nothing."""
    vis = area.visibility(bvh, resolution=bins)
    depth, end = vis.depth.ravel(), vis.rays[:, 7]
    return [None if d >= e else float(f"{d:.6g}") for d, e in zip(depth, end, strict=True)]


def cell_table(scene) -> tuple[np.ndarray, int]:
    """The top-level index's leaf cells (rows of CELL_COLUMNS), those listing areas first, at
    most MAX_CELLS of them; and how many there are in all."""
    cells = scene.index_cells()
    table = cells[CELL_COLUMNS].to_numpy(dtype=np.float32)
    table = table[np.argsort(-table[:, 6], kind="stable")]
    return table[:MAX_CELLS], len(cells)


def case_view(case, area, area_spec: dict, scene, own, closest, allhits, rays, window,
              view_depth: int = VIEW_DEPTH) -> dict:
    """Everything the viewer shows of one case under one build, as arrays and plain values."""
    def tree(bvh, name):
        table, levels = node_table(bvh, area, view_depth)
        return {"table": table, "levels": levels, "name": name, "heuristic": bvh.heuristic,
                "orientation": bvh.orientation, "nodes": bvh.node_count, "depth": bvh.depth,
                "triangles": bvh.triangle_count, "pah_cost": bvh.cost(area=area, tree="binary"),
                "sah_cost": bvh.cost(tree="binary")}

    cells, cell_count = cell_table(scene)
    closest_cost = closest.local_cost + closest.fallback_cost
    allhits_cost = allhits.local_cost + allhits.fallback_cost
    return {
        "name": case.name, "build": case.build, "label": case.label, "scene": case.scene,
        "area": {"name": case.area, "kind": area.kind, "spec": {k: v for k, v in area_spec.items() if k != "kind"},
                 "corners": area.corners.tolist(), "window": window_corners(area).tolist(),
                 "half_size": area.window[2].tolist()},
        "top_level": {"kind": scene.top_level, "cells": cells, "cell_count": cell_count},
        "bvhs": [tree(own, "local"), tree(scene.global_bvh, "global")],
        "rays": ray_table(rays, closest, allhits, scene.mesh.bounds),
        "heat": {"bins": HEAT_BINS, "closest": heat_grid(area, window, closest_cost),
                 "all_hits": heat_grid(area, window, allhits_cost)},
        "visibility": {"bins": VISIBILITY_BINS, "depth": visibility_grid(area, scene.global_bvh)},
        "summary": {"rays": len(rays), "closest_cost": float(closest_cost.mean()),
                    "all_hits_cost": float(allhits_cost.mean()),
                    "resolved_locally": float(closest.resolved_locally.mean())},
    }


def _save(out: Path, folder: str, table: np.ndarray) -> str:
    """Writes a table under its content's hash (identical trees are written once). A file of
    that name is reused only when it holds exactly these bytes: one cut short is written again."""
    data = np.ascontiguousarray(table, dtype="<f4").tobytes()
    name = f"{folder}/{hashlib.sha1(data).hexdigest()[:16]}.bin"
    path = out / name
    if not (path.is_file() and path.stat().st_size == len(data) and path.read_bytes() == data):
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return name


def write_mesh(mesh: Mesh, path: Path) -> None:
    import trimesh

    path.parent.mkdir(parents=True, exist_ok=True)
    tm = trimesh.Trimesh(mesh.vertices.astype(np.float32), mesh.faces.astype(np.int64), process=False)
    path.write_bytes(tm.export(file_type="glb"))


def write_viewer_data(name: str, views: list[dict], meshes: dict[str, Mesh], out: Path) -> list[Path]:
    """Writes `out/viewer/`: manifest.json, meshes/<scene>.glb and the tables; returns the paths
    written. `meshes` maps each case's scene to its Mesh."""
    root = Path(out) / "viewer"
    root.mkdir(parents=True, exist_ok=True)
    scenes = {}
    for scene, mesh in meshes.items():
        file = f"meshes/{scene}.glb"
        write_mesh(mesh, root / file)
        lo, hi = mesh.bounds
        scenes[scene] = {"mesh": file, "triangles": mesh.triangle_count, "bounds": [lo.tolist(), hi.tolist()]}
    cases = []
    for v in views:
        bvhs = [{**{k: x for k, x in b.items() if k != "table"}, "file": _save(root, "bvh", b["table"]),
                 "rows": len(b["table"])} for b in v["bvhs"]]
        cells = v["top_level"]["cells"]
        cases.append({**{k: x for k, x in v.items() if k not in ("bvhs", "rays", "top_level")},
                      "id": f"{v['name']}/{v['build']}", "bvhs": bvhs,
                      "top_level": {"kind": v["top_level"]["kind"], "cell_count": v["top_level"]["cell_count"],
                                    "file": _save(root, "cells", cells), "rows": len(cells)},
                      "rays": {"file": _save(root, "rays", v["rays"]), "rows": len(v["rays"])}})
    manifest = {"format": FORMAT, "name": name, "columns": {"bvh": NODE_COLUMNS, "cells": CELL_COLUMNS,
                                                           "rays": RAY_COLUMNS},
                "scenes": scenes, "cases": cases}
    (root / "manifest.json").write_text(json.dumps(manifest, allow_nan=False, default=_plain))
    return [root / "manifest.json"]


def _plain(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} to the viewer manifest")
