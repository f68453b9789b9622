"""Local trees built for closest and any hits on the paper's suite: the 64 cases of
experiments/paper.toml and its 1.8 x 1.8 variant, each built four ways over every axis (40 bins,
the suite's): SAH, the all-hits PAH, and PAH for closest and for any hits (query="closest" /
"any": of the candidates on P_reach, on the area's P and on SA, the one the area's visibility
predicts cheapest; docs/visibility.md). Per configuration group, for each query the cost of
the build for it and of the all-hits PAH over SAH's (geometric mean of the per-case ratios, and
the cases each wins), the prediction's mean error, and the scene build times.

Then the wall clock (--timing-repeats, 0 to skip): per case, the local tree built for closest
hits (binary, as in the suite, and 8-wide) and for any hits (binary) against SAH's over the same
triangles (the area's volume's), tracing the case's own rays under that query on one thread,
in turns; the cases where the tree built for the query is faster, where it is SAH's own tree,
and where it is slower, per group.

    python bench/closest_builds.py [--rays N] [--resolution 256] [--timing-repeats 7] [--width 2]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table
from vs_embree import median_seconds

import bvhlab
from bvhlab.area import area_from_spec
from bvhlab.experiment import Experiment
from bvhlab.experiment.factories import make_rays
from bvhlab.experiment.runner import _scene_mesh
from bvhlab.experiment.spec import check_document, read_document
from bvhlab.report import GROUP, geometric_mean, ratios

PAPER = Path(__file__).resolve().parent.parent / "experiments" / "paper.toml"
GLOBAL = {"heuristic": "sah", "orientation": "longest", "bins": 40}
QUERIES = {"closest": ("closest-hit", "closest_estimate_error"), "any": ("any-hit", "any_estimate_error")}


def study(rays: int | None, resolution: int, width: int = 2) -> Experiment:
    """The suite with its builds replaced by the four over every axis, local trees `width` wide."""
    doc = read_document(PAPER)
    local = {"orientation": "all", "bins": 40, "width": width}
    doc["builds"] = {
        "sah_all": {"local": {"heuristic": "sah", **local}, "global": GLOBAL},
        "pah_all": {"local": {"heuristic": "pah", **local}, "global": GLOBAL},
        **{f"pah_{q}": {"local": {"heuristic": "pah", **local, "query": q, "visibility_resolution": resolution},
                        "global": GLOBAL} for q in QUERIES},
    }
    for case in doc["cases"]:
        case["builds"] = list(doc["builds"])
        if rays is not None:
            case["rays"]["count"] = rays
    return Experiment([check_document(doc, str(PAPER), PAPER.parent, {})], str(PAPER))


def query_table(r, query: str) -> Table:
    label, error_column = QUERIES[query]
    build = f"pah_{query}"
    built, allhits = ratios(r, build, "sah_all"), ratios(r, "pah_all", "sah_all")
    column = f"{label} ratio"
    table = Table(title=f"{label} cost over SAH's (every axis), per configuration group of the paper's suite")
    for col in ("kind", "case", "cases", f"PAH for {query}", "wins", "all-hits PAH", "wins ",
                "kept reach / pah / sah", "prediction error", "scene build s SAH / PAH / for query"):
        table.add_column(col, justify="right")
    groups = [(key, g) for key, g in built.groupby(GROUP, sort=False)] + [(("all", ""), built)]
    for key, g in groups:
        names = set(g.name)
        a = allhits[allhits.name.isin(names)]
        rows = r[r.name.isin(names)]
        error = rows[rows.build == build][error_column]
        kept = rows[rows.build == build].local_query_kept.value_counts()
        # The scene's build (the same global tree and index in each): a tree built for a query
        # builds its three candidates and traces the visibility's rays through each.
        seconds = [rows[rows.build == b].scene_build_seconds.mean() for b in ("sah_all", "pah_all", build)]
        table.add_row(str(key[0]), str(key[1]), str(len(g)),
                      f"{geometric_mean(g[column]):.3f}", f"{int((g[column] < 1).sum())}",
                      f"{geometric_mean(a[column]):.3f}", f"{int((a[column] < 1).sum())}",
                      " / ".join(str(int(kept.get(c, 0))) for c in ("reach", "pah", "sah")),
                      f"{np.mean(np.abs(error)) * 100:.1f}%", " / ".join(f"{s:.2f}" for s in seconds))
    return table


WALL_CLOCK = (("closest", 2), ("closest", 8), ("any", 2))  # the query and width of each table column


def wall_clock(experiment: Experiment, resolution: int, repeats: int, console: Console) -> Table:
    """Mrays/s of the builds for closest and any hits over SAH's on each case's rays under that
    query (one thread), per group."""
    import pandas as pd

    rows, meshes = [], {}
    cases = [(spec, case) for spec, case in experiment.cases if case.build == "sah_all"]
    params = dict(orientation="all", bins=40)
    with console.status("wall clock") as status:
        for k, (spec, case) in enumerate(cases):
            status.update(f"wall clock: case {k + 1} of {len(cases)}, {case.name}")
            if case.scene not in meshes:
                meshes[case.scene] = _scene_mesh(spec, case.scene)
            mesh = meshes[case.scene]
            area = area_from_spec(spec.areas[case.area])
            rays = make_rays(case.rays, area, mesh)
            tris = area.select_triangles(mesh)
            row = {"kind": area.kind, "case": case.label}
            for query, width in WALL_CLOCK:
                sah = bvhlab.build_bvh(mesh, triangles=tris, width=width, **params)
                built = bvhlab.build_bvh(mesh, heuristic="pah", area=area, triangles=tris, width=width, query=query,
                                         visibility_resolution=resolution, **params)
                times = {"sah": [], "built": []}
                for _ in range(repeats):  # in turns, so that both see the same machine
                    for label, tree in (("sah", sah), ("built", built)):
                        times[label].append(median_seconds(lambda t=tree: t.intersect(rays, query, threads=1), 3))
                row[f"speed-up {query} w{width}"] = float(np.median(times["sah"]) / np.median(times["built"]))
                row[f"same {query} w{width}"] = bool(np.array_equal(built.nodes(), sah.nodes()))  # a tie
            rows.append(row)
    d = pd.DataFrame(rows)
    table = Table(title=f"Wall clock: the builds for a query, Mrays/s over SAH's on each case's rays under it (one "
                        f"thread, medians of {repeats}); faster / SAH's own tree / slower, and the geometric mean")
    for col in ("kind", "case", "cases", *(c for q, w in WALL_CLOCK for c in (f"{q}, width {w}", f"{q} w{w} mean"))):
        table.add_column(col, justify="right")

    def counts(g, key) -> str:
        same, faster = g[f"same {key}"], g[f"speed-up {key}"] > 1
        return f"{int((faster & ~same).sum())} / {int(same.sum())} / {int((~faster & ~same).sum())}"

    groups = [(key, g) for key, g in d.groupby(GROUP, sort=False)] + [(("all", ""), d)]
    for key, g in groups:
        table.add_row(str(key[0]), str(key[1]), str(len(g)),
                      *(x for q, w in WALL_CLOCK for x in (counts(g, f"{q} w{w}"),
                                                           f"{geometric_mean(g[f'speed-up {q} w{w}']):.3f}")))
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rays", type=int, default=None, help="rays per case (default: the suite's)")
    parser.add_argument("--resolution", type=int, default=256, help="the visibility's raster")
    parser.add_argument("--timing-repeats", type=int, default=7, help="wall-clock runs per tree (0: none)")
    parser.add_argument("--width", type=int, default=2, choices=(2, 4, 8),
                        help="the local trees' width in the cost tables (the suite's: 2)")
    args = parser.parse_args()
    console = Console(width=160)
    experiment = study(args.rays, args.resolution, args.width)
    r = experiment.run(progress=True).results
    for query in QUERIES:
        console.print(query_table(r, query))
    if args.timing_repeats > 0:
        console.print(wall_clock(experiment, args.resolution, args.timing_repeats, console))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
