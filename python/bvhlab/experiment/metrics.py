"""One experiment case under one build, measured: the paper's columns (snake_case), the costs
a renderer pays, the break-even figures, and the per-ray and per-node records."""

from __future__ import annotations

import time

import numpy as np

from ..area import area_from_spec
from ..break_even import break_even_row
from ..scene import Scene
from ..viewdata import case_view
from .factories import make_rays
from .spec import heuristics_label


def _counters(hits, prefix: str) -> np.ndarray:
    """Nodes entered plus triangle tests: the paper's "intersections"."""
    return (getattr(hits, f"{prefix}_interior_visits") + getattr(hits, f"{prefix}_leaf_visits")
            + getattr(hits, f"{prefix}_triangle_tests")).astype(np.float64)


def _paper_costs(hits, local: tuple[float, float], global_: tuple[float, float]) -> dict[str, float]:
    """The original's real costs: per BVH traversed, 2 C_box an interior node whose box the ray
    meets and C_tri a triangle test (no root box test); "without fallback" and "only fallback"
    averaged over the rays that traversed that BVH, the others over all rays."""
    def cost(prefix, c):
        return (2 * c[0] * getattr(hits, f"{prefix}_interior_visits")
                + c[1] * getattr(hits, f"{prefix}_triangle_tests")).astype(np.float64)

    local_cost, fallback_cost, alone = cost("local", local), cost("fallback", global_), cost("global", global_)
    in_local, in_fallback = hits.local_box_tests > 0, hits.fallback_box_tests > 0
    return {"real_cost_with_fallback": float((local_cost + fallback_cost).mean()),
            "real_cost_without_fallback": float(local_cost[in_local].mean()) if in_local.any() else 0.0,
            "only_fallback_cost": float(fallback_cost[in_fallback].mean()) if in_fallback.any() else 0.0,
            "fallback_bvh_cost": float(alone.mean())}


def _error(estimate: float, measured: float) -> float:
    """The estimate's error relative to the measured cost (0 where nothing was measured)."""
    return (estimate - measured) / measured if measured else 0.0


def window_coordinates(area, rays: np.ndarray) -> np.ndarray:
    """(n, 2): where each ray crosses the area's window (the rectangle, or the image plane)."""
    f = area.frame
    o = rays[:, 0:3].astype(np.float64) - f["origin"]
    if area.kind == "plane":
        return np.stack([o @ f["right"], o @ f["up"]], axis=1)
    d = rays[:, 4:7].astype(np.float64)
    z = d @ f["forward"]
    return np.stack([(d @ f["right"]) / z, (d @ f["up"]) / z], axis=1)


def run_case(spec, case, mesh, threads=None, viewer: bool = True) -> tuple[dict, object | None, object, dict | None]:
    """(results row, per-ray DataFrame or None, per-node DataFrame of the local BVH, what the
    viewer shows of the case (see bvhlab.viewdata; None without `viewer`))."""
    import pandas as pd

    build = spec.builds[case.build]
    paper = build["paper"]
    area = area_from_spec(spec.areas[case.area])
    rays = make_rays(case.rays, area, mesh, paper=paper["paper_rays"])
    start = time.perf_counter()
    scene = Scene(mesh, [area], local=dict(build["local"]), global_=dict(build["global"]), top_level=build["top_level"],
                  top_level_params=build["top_level_params"], affinity_deg=build["affinity_deg"],
                  compat=build["compat"], threads=threads, paper_octree=paper["paper_octree"])
    scene_seconds = time.perf_counter() - start
    own = scene.local_bvh(0)
    if own is None:
        raise ValueError(f"case {case.name!r}: area {case.area!r} meets no triangle of {case.scene!r}")
    summary = own.summary(area=area, levels=tuple(spec.levels))
    allhits = scene.trace(rays, mode="all", stats=True, compare_global=True, threads=threads)
    closest = scene.trace(rays, mode="closest", stats=True, compare_global=True, threads=threads)
    be = break_even_row(closest, 0)
    if paper["paper_probability"] or paper["paper_cost_counting"]:
        root_test = not paper["paper_cost_counting"]
        estimated_pah = own.paper_cost(area, probability=paper["paper_probability"], root_test=root_test)
        estimated_sah = own.paper_cost(None, root_test=root_test)
    else:
        estimated_pah, estimated_sah = own.cost(area=area), own.cost()
    # The closest- and any-hit predictions (docs/visibility.md): the area's visibility through
    # the global BVH, at the build's visibility resolution, its cell rays traced through the local
    # tree (and P_reach's sum beside it); none for the original's cost counting.
    anyhit = scene.trace(rays, mode="any", stats=True, threads=threads)
    closest_real, any_real = float(closest.local_cost.mean()), float(anyhit.local_cost.mean())
    estimated_closest = estimated_reach = estimated_any = float("nan")
    if not (paper["paper_probability"] or paper["paper_cost_counting"]):
        vis = area.visibility(scene.global_bvh, resolution=int(build["local"].get("visibility_resolution", 256)),
                              threads=threads)
        estimated_closest = own.cost(area=area, query="closest", visibility=vis, threads=threads)
        estimated_reach = own.cost(area=area, query="closest", visibility=vis, model="reach")
        estimated_any = own.cost(area=area, query="any", visibility=vis, threads=threads)
    if paper["paper_cost_counting"]:
        glob = scene.global_bvh
        real = _paper_costs(allhits, (own.c_box, own.c_tri), (glob.c_box, glob.c_tri))
    else:
        real = {"real_cost_with_fallback": float((allhits.local_cost + allhits.fallback_cost).mean()),
                "real_cost_without_fallback": float(allhits.local_cost.mean()),
                "only_fallback_cost": float(allhits.fallback_cost.mean()),
                "fallback_bvh_cost": float(allhits.global_cost.mean())}
    real_without = real["real_cost_without_fallback"]
    memory = scene.memory
    row = {
        "scene": case.scene, "kind": area.kind, "case": case.label, "heuristics": heuristics_label(build),
        "build": case.build, "name": case.name,
        "triangles": mesh.triangle_count, "local_triangles": own.triangle_count, "rays": len(rays),
        "estimated_pah_cost": estimated_pah,
        "estimated_sah_cost": estimated_sah,
        "real_cost_with_fallback": real["real_cost_with_fallback"],
        "intersections_with_fallback": float((_counters(allhits, "local") + _counters(allhits, "fallback")).mean()),
        "real_cost_without_fallback": real_without,
        "intersections_without_fallback": float(_counters(allhits, "local").mean()),
        "only_fallback_cost": real["only_fallback_cost"],
        "fallback_bvh_cost": real["fallback_bvh_cost"],
        "hit_percentage": 100 * float(allhits.hit.mean()),
        "pah_estimate_error": _error(estimated_pah, real_without),
        "sah_estimate_error": _error(estimated_sah, real_without),
        "closest_cost_with_fallback": float((closest.local_cost + closest.fallback_cost).mean()),
        "closest_cost_without_fallback": closest_real,
        "closest_global_cost": float(closest.global_cost.mean()),
        "estimated_closest_cost": estimated_closest,
        "closest_estimate_error": _error(estimated_closest, closest_real),
        "estimated_closest_reach_cost": estimated_reach,
        "closest_reach_estimate_error": _error(estimated_reach, closest_real),
        "any_cost_with_fallback": float((anyhit.local_cost + anyhit.fallback_cost).mean()),
        "any_cost_without_fallback": any_real,
        "estimated_any_cost": estimated_any,
        "any_estimate_error": _error(estimated_any, any_real),
        "local_query_kept": own.query_build["kept"] if own.query_build else "",
        "lookup_cost": float(closest.lookup_cost.mean()),
        "h": be["h"], "h_star": be["h_star"], "verdict": be["verdict"],
        **{k: v for k, v in summary.items() if k.startswith("overlapping_pct")},
        "max_level": summary["max_level"], "node_count": summary["node_count"], "leaf_count": summary["leaf_count"],
        "fallback_share": summary["fallback_share"], "mean_orientations_tried": summary["mean_orientations_tried"],
        "local_build_seconds": own.build_seconds, "scene_build_seconds": scene_seconds,
        **{k: v for k, v in summary.items() if k.startswith("build_") and k != "build_seconds"},
        "memory_local_bytes": memory["local"][0], "memory_ray_space_bytes": memory["ray_space"][0],
        "memory_global_bytes": memory["global"], "memory_index_bytes": memory["index"],
    }
    w = window_coordinates(area, rays)
    view = case_view(case, area, spec.areas[case.area], scene, own, closest, allhits, rays, w,
                     view_depth=spec.view_depth) if viewer else None
    per_ray = None
    if spec.per_ray:
        per_ray = pd.DataFrame({"name": case.name, "build": case.build, "window_x": w[:, 0], "window_y": w[:, 1],
                                "all_hits_cost": allhits.local_cost + allhits.fallback_cost,
                                "closest_cost": closest.local_cost + closest.fallback_cost,
                                "global_cost": closest.global_cost, "resolved_locally": closest.resolved_locally,
                                "hit": closest.hit, "t": closest.t, "prim": closest.prim})
    nodes = own.construction()
    nodes.insert(0, "build", case.build)
    nodes.insert(0, "name", case.name)
    return with_sweep((row, per_ray, nodes, view), case.sweep)


def with_sweep(outcome: tuple, sweep: dict) -> tuple:
    """A case's outcome labelled with a sweep point: `sweep_<key>` in its row, and as columns of
    its per-ray and per-node tables (an outcome computed once may serve several points)."""
    row, per_ray, nodes, view = outcome
    columns = {f"sweep_{k}": v for k, v in sweep.items()}
    row = {k: v for k, v in row.items() if not k.startswith("sweep_")}
    keys = list(row)
    at = keys.index("name") + 1
    row = dict(list(row.items())[:at] + list(columns.items()) + list(row.items())[at:])
    tables = []
    for table in (per_ray, nodes):
        if table is not None:
            table = table.drop(columns=[c for c in table.columns if c.startswith("sweep_")])
            for i, (k, v) in enumerate(columns.items()):
                table.insert(2 + i, k, [v] * len(table))
        tables.append(table)
    return row, tables[0], tables[1], dict(view) if view is not None else None

