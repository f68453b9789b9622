"""Does specialising pay? The break-even of an area: from the measured costs of its rays (the
share h answered locally against the threshold h*), from measured time beside them, and the
verdict in words."""

from __future__ import annotations

import time

import numpy as np

from . import _core

QUERIES = _core.MODES  # a query is a traversal mode


def break_even_row(hits, area: int) -> dict:
    """The break-even figures for the rays of `hits` affine to `area` (traced with stats and
    compare_global): rays, h, h_star, lookup_cost, local_cost, fallback_cost (of the rays that
    fell back), global_cost, specialised_cost and verdict."""
    sel = hits.area == area
    if not sel.any():
        return dict(rays=0, h=np.nan, h_star=np.nan, verdict="no affine rays")
    h = float(hits.resolved_locally[sel].mean())
    lookup, loc = float(hits.lookup_cost[sel].mean()), float(hits.local_cost[sel].mean())
    fell = sel & ~hits.resolved_locally
    fb = float(hits.fallback_cost[fell].mean()) if fell.any() else 0.0
    glob = float(hits.global_cost[sel].mean())
    special = lookup + loc + (1 - h) * fb
    h_star = 1 - (glob - lookup - loc) / fb if fb > 0 else (-np.inf if glob > lookup + loc else np.inf)
    return dict(rays=int(sel.sum()), h=h, h_star=h_star, lookup_cost=lookup, local_cost=loc, fallback_cost=fb,
                global_cost=glob, specialised_cost=special, verdict="specialise" if special < glob else "global")


def reading(row: dict) -> str:
    """One sentence that says what a break-even row means (its verdict, h against h*, and the
    measured time when there is one)."""
    if row["rays"] == 0:
        return "no ray of the batch is affine to this area: nothing to judge"
    h, h_star, special, glob = row["h"], row["h_star"], row["specialised_cost"], row["global_cost"]
    local = row["lookup_cost"] + row["local_cost"]
    costs = f"expected cost {special:.3g} against {glob:.3g} in the global BVH alone"
    if np.isinf(h_star) and h_star > 0:
        why = (f"every ray is answered locally (h = {h:.2f}), yet the lookup and local traversal alone cost "
               f"{local:.3g} against {glob:.3g} globally, so no share answered locally would pay (h* = inf)")
    elif np.isinf(h_star):
        why = (f"every ray is answered locally (h = {h:.2f}) and that alone costs {local:.3g} against {glob:.3g} "
               "globally, so it pays whatever share falls back (h* = -inf)")
    elif h_star > 1:
        why = (f"the lookup and local traversal alone cost {local:.3g}, more than the global BVH's {glob:.3g}, "
               f"so it would pay only for h above h* = {h_star:.2f}, which no share reaches (h = {h:.2f}); {costs}")
    elif h_star <= 0:
        why = f"it pays even if every ray fell back (h* = {h_star:.2f}, h = {h:.2f}); {costs}"
    else:
        side = "at least" if h >= h_star else "below"
        why = (f"{h:.0%} of the rays are answered locally, {side} the {h_star:.0%} at which the area pays "
               f"(h* = {h_star:.2f}); {costs}")
    text = f"{'specialise' if row['verdict'] == 'specialise' else 'keep the global BVH'}: {why}"
    if "speedup" in row and np.isfinite(row["speedup"]):
        measured = "specialise" if row["speedup"] > 1 else "global"
        text += (f"; measured, the scene takes {row['specialised_seconds_per_ray'] * 1e9:.0f} ns a ray against "
                 f"{row['global_seconds_per_ray'] * 1e9:.0f} ns ({row['speedup']:.2f}x)")
        if measured != row["verdict"]:
            text += ", so time disagrees with the cost model here"
    return text


def best_seconds(run, repeats: int) -> float:
    """The shortest of `repeats` runs of `run()`, in seconds."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def break_even_table(scene, rays: np.ndarray, query: str, threads, timing: bool, repeats: int):
    """Scene.break_even's table (see there)."""
    import pandas as pd

    from .errors import ParameterError
    from .rays import check_rays

    if query not in QUERIES:
        raise ParameterError(f"unknown query {query!r} (expected one of {', '.join(map(repr, QUERIES))})")
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ParameterError(f"repeats must be a positive integer, got {repeats!r}")
    rays = check_rays(rays)
    hits = scene.trace(rays, query, stats=True, compare_global=True, threads=threads)
    rows = []
    for i, area in enumerate(scene.areas):
        row = dict(area=i, kind=area.kind, query=query) | break_even_row(hits, i)
        if timing and row["rays"] > 0:
            own = np.ascontiguousarray(rays[hits.area == i])
            special = best_seconds(lambda own=own: scene.trace(own, query, threads=threads), repeats)
            glob = min(best_seconds(lambda own=own, order=order: scene.global_bvh.intersect(
                own, query, threads=threads, order=order), repeats) for order in ("caller", "coherent"))
            row |= dict(specialised_seconds_per_ray=special / len(own), global_seconds_per_ray=glob / len(own),
                        speedup=glob / special if special > 0 else np.nan)
        row["reading"] = reading(row)
        rows.append(row)
    return pd.DataFrame(rows)
