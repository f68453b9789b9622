"""The built-in collectors over a build's per-node records (Bvh.construction()): the figures
the paper reported for each BVH, from one DataFrame."""

from __future__ import annotations

import numpy as np


def sibling_overlap(bvh, area, depth: int, culled: bool) -> float:
    """Mean over the interior nodes at `depth` of 100 |pi(L) n pi(R)| / |pi(L) u pi(R)|, the
    overlap of the two children's projections on the area's window (clipped to it if culled).
    NaN when no interior node is at that depth."""
    nodes = bvh.nodes()
    df = bvh.construction()
    parents = df.loc[(df.depth == depth) & ~df.leaf, "index"].to_numpy()
    if len(parents) == 0:
        return float("nan")
    left = nodes["first"][parents]
    lo_a, hi_a = np.ascontiguousarray(nodes["lo"][left]), np.ascontiguousarray(nodes["hi"][left])
    lo_b, hi_b = np.ascontiguousarray(nodes["lo"][left + 1]), np.ascontiguousarray(nodes["hi"][left + 1])
    out = np.empty(len(parents))
    area._core.overlap(lo_a, hi_a, lo_b, hi_b, culled, out)
    return float(100 * out.mean())


def summarize(bvh, area=None, levels=(1, 2, 3, 4, 5)) -> dict:
    """Of the binary tree the builder made: max_level, node_count, leaf_count,
    leaf_size_histogram ({size: leaves}), sah_cost, pah_cost (with an area), fallback_share (of
    the interior nodes), mean_orientations_tried, overlapping_pct_<level> and
    overlapping_pct_culled_<level> (with an area); build_seconds, the phases
    build_prepare_seconds, build_tree_seconds, build_reorder_seconds and
    build_collapse_seconds (the wide tree made from it, for width 4 and 8), and, with
    per-node timings compiled in (CMake option BVHLAB_NODE_TIMINGS), node_seconds (their sum)."""
    area = area if area is not None else bvh.area
    df = bvh.construction()
    interior = df[~df.leaf]
    sizes, counts = np.unique(df.loc[df.leaf, "count"], return_counts=True)
    out = {
        "max_level": int(df.depth.max()),
        "node_count": bvh.node_count,
        "leaf_count": bvh.leaf_count,
        "leaf_size_histogram": {int(s): int(c) for s, c in zip(sizes, counts, strict=True)},
        "sah_cost": bvh.cost(tree="binary"),
        "fallback_share": float((interior.strategy == "fallback").mean()) if len(interior) else 0.0,
        "mean_orientations_tried": float(interior.orientations_tried.mean()) if len(interior) else 0.0,
        "build_seconds": bvh.build_seconds,
        **{f"build_{phase}_seconds": t
           for phase, t in zip(("prepare", "tree", "reorder", "collapse"), bvh._core.timings, strict=True)},
        "node_seconds": float(df.seconds.sum()),
    }
    if area is not None:
        out["pah_cost"] = bvh.cost(area=area, tree="binary")
        for level in levels:
            out[f"overlapping_pct_{level}"] = sibling_overlap(bvh, area, level, culled=False)
            out[f"overlapping_pct_culled_{level}"] = sibling_overlap(bvh, area, level, culled=True)
    return out
