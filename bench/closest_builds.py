"""Local trees built for closest hits on the paper's suite: the 64 cases of experiments/paper.toml,
each built three ways over every axis (40 bins, the suite's): SAH, the all-hits PAH, and PAH on
the area's P_reach (query="closest", docs/visibility.md). Per configuration group the
closest-hit cost of each PAH build over SAH's (geometric mean of the per-case ratios, and the
cases it wins), the closest-hit prediction's mean error, and the local build times.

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


def study(rays: int | None, resolution: int) -> Experiment:
    """The suite with its builds replaced by the three over every axis."""
    doc = read_document(PAPER)
    doc["builds"] = {
        "sah_all": {"local": {"heuristic": "sah", "orientation": "all", "bins": 40}, "global": GLOBAL},
        "pah_all": {"local": {"heuristic": "pah", "orientation": "all", "bins": 40}, "global": GLOBAL},
        "pah_closest": {"local": {"heuristic": "pah", "orientation": "all", "bins": 40, "query": "closest",
                                  "visibility_resolution": resolution}, "global": GLOBAL},
    }
    for case in doc["cases"]:
        case["builds"] = list(doc["builds"])
        if rays is not None:
            case["rays"]["count"] = rays
    return Experiment([check_document(doc, str(PAPER), PAPER.parent, {})], str(PAPER))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rays", type=int, default=None, help="rays per case (default: the suite's)")
    parser.add_argument("--resolution", type=int, default=256, help="the visibility's raster")
    args = parser.parse_args()
    console = Console(width=160)
    result = study(args.rays, args.resolution).run(progress=True)
    r = result.results
    closest = ratios(r, "pah_closest", "sah_all")
    allhits = ratios(r, "pah_all", "sah_all")
    table = Table(title="Closest-hit cost over SAH's (every axis), per configuration group of the paper's suite")
    for col in ("kind", "case", "cases", "P_reach PAH", "wins", "all-hits PAH", "wins ",
                "closest prediction error", "build s SAH / PAH / P_reach"):
        table.add_column(col, justify="right")
    groups = [(key, g) for key, g in closest.groupby(GROUP, sort=False)] + [(("all", ""), closest)]
    for key, g in groups:
        names = set(g.name)
        a = allhits[allhits.name.isin(names)]
        rows = r[r.name.isin(names)]
        error = rows[rows.build == "pah_closest"].closest_estimate_error
        seconds = [rows[rows.build == b].local_build_seconds.mean() for b in ("sah_all", "pah_all", "pah_closest")]
        table.add_row(str(key[0]), str(key[1]), str(len(g)),
                      f"{geometric_mean(g['closest-hit ratio']):.3f}", f"{int((g['closest-hit ratio'] < 1).sum())}",
                      f"{geometric_mean(a['closest-hit ratio']):.3f}", f"{int((a['closest-hit ratio'] < 1).sum())}",
                      f"{np.mean(np.abs(error)) * 100:.1f}%", " / ".join(f"{s:.2f}" for s in seconds))
    console.print(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
