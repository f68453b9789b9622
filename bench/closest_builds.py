"""Local trees built for closest and any hits on the paper's suite: the 64 cases of
experiments/paper.toml and its 1.8 x 1.8 variant, each built four ways over every axis (40 bins,
the suite's): SAH, the all-hits PAH, and PAH for closest and for any hits (query="closest" /
"any": of the candidates on P_reach, on the area's P and on SA, the one the area's visibility
predicts cheapest; docs/visibility.md). Per configuration group, for each query the cost of
the build for it and of the all-hits PAH over SAH's (geometric mean of the per-case ratios, and
the cases each wins), the prediction's mean error, and the scene build times.

    python bench/closest_builds.py [--rays N] [--resolution 256]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from bvhlab.experiment import Experiment
from bvhlab.experiment.spec import check_document, read_document
from bvhlab.report import GROUP, geometric_mean, ratios

PAPER = Path(__file__).resolve().parent.parent / "experiments" / "paper.toml"
GLOBAL = {"heuristic": "sah", "orientation": "longest", "bins": 40}
QUERIES = {"closest": ("closest-hit", "closest_estimate_error"), "any": ("any-hit", "any_estimate_error")}


def study(rays: int | None, resolution: int) -> Experiment:
    """The suite with its builds replaced by the four over every axis."""
    doc = read_document(PAPER)
    local = {"orientation": "all", "bins": 40}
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
                "prediction error", "scene build s SAH / PAH / for query"):
        table.add_column(col, justify="right")
    groups = [(key, g) for key, g in built.groupby(GROUP, sort=False)] + [(("all", ""), built)]
    for key, g in groups:
        names = set(g.name)
        a = allhits[allhits.name.isin(names)]
        rows = r[r.name.isin(names)]
        error = rows[rows.build == build][error_column]
        # The scene's build (the same global tree and index in each): a tree built for a query
        # builds its three candidates and traces the visibility's rays through each.
        seconds = [rows[rows.build == b].scene_build_seconds.mean() for b in ("sah_all", "pah_all", build)]
        table.add_row(str(key[0]), str(key[1]), str(len(g)),
                      f"{geometric_mean(g[column]):.3f}", f"{int((g[column] < 1).sum())}",
                      f"{geometric_mean(a[column]):.3f}", f"{int((a[column] < 1).sum())}",
                      f"{np.mean(np.abs(error)) * 100:.1f}%", " / ".join(f"{s:.2f}" for s in seconds))
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rays", type=int, default=None, help="rays per case (default: the suite's)")
    parser.add_argument("--resolution", type=int, default=256, help="the visibility's raster")
    args = parser.parse_args()
    console = Console(width=160)
    r = study(args.rays, args.resolution).run(progress=True).results
    for query in QUERIES:
        console.print(query_table(r, query))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
