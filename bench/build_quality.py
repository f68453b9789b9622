"""What spatial splits and reinsertion do to PAH trees: the paper's suite (experiments/paper.toml,
64 cases) with its local PAH trees built over every axis, plain, with 3 rounds of reinsertion,
with spatial splits, and with both (quality="high"). Per configuration group: the mean
measured all-hits and closest-hit cost of the area's own rays through the local tree, the gain
of each option against the plain build, the mean local build time and its ratio, and how many
cases got dearer. (The SAH builds of the suite are left out: the options lower the cost they
are built for, and SAH trees are not built for the area's rays.)

    python bench/build_quality.py [--rays 20000]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd
from rich.console import Console
from rich.table import Table

from bvhlab.experiment import Experiment

SUITE = Path(__file__).resolve().parent.parent / "experiments" / "paper.toml"
VARIANTS = {
    "plain": [],
    "reinsertion": ["builds.*.local.optimize=3"],
    "spatial": ["builds.*.local.spatial_splits=true"],
    "high": ['builds.*.local.quality="high"'],
}


def run(variant: list[str], rays: int | None) -> pd.DataFrame:
    overrides = ['builds.*.local.orientation="all"', *variant] + ([f"cases.rays.count={rays}"] if rays else [])
    df = Experiment.from_toml(SUITE, overrides).run(progress=True).results
    # Over every axis the suite's two PAH builds are the same build: one of them per case.
    df = df[df.heuristics.str.startswith("pah")].drop_duplicates("name").copy()
    df["group"] = df["kind"] + " " + df["case"]
    return df.set_index("name")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rays", type=int, default=None, help="rays per case (default: the suite's)")
    args = parser.parse_args()
    console = Console(width=200)
    runs = {}
    for name, variant in VARIANTS.items():
        console.print(f"running the suite: {name}")
        runs[name] = run(variant, args.rays)
    plain = runs["plain"]
    table = Table(title="PAH over every axis on the paper's suite: spatial splits and reinsertion against the plain "
                        "build (gain: lower mean cost, %)")
    short = {"reinsertion": "R", "spatial": "S", "high": "R+S"}
    cols = ["group", "cases", "all-hits", "closest"]
    for name in list(VARIANTS)[1:]:
        cols += [f"all {short[name]}", f"closest {short[name]}", f"build {short[name]}", f"dearer {short[name]}"]
    cols += ["build ms"]
    for col in cols:
        table.add_column(col, justify="left" if col == "group" else "right")

    def row(label: str, rows: pd.Index) -> list[str]:
        base = plain.loc[rows]
        out = [label, str(len(rows)), f"{base.real_cost_without_fallback.mean():.2f}",
               f"{base.closest_cost_without_fallback.mean():.2f}"]
        for name in list(VARIANTS)[1:]:
            other = runs[name].loc[rows]
            gain_all = 100 * (1 - other.real_cost_without_fallback.mean() / base.real_cost_without_fallback.mean())
            gain_closest = 100 * (1 - other.closest_cost_without_fallback.mean() /
                                  base.closest_cost_without_fallback.mean())
            build = other.local_build_seconds.mean() / base.local_build_seconds.mean()
            dearer = int((other.real_cost_without_fallback > base.real_cost_without_fallback * (1 + 1e-9)).sum())
            out += [f"{gain_all:.1f}", f"{gain_closest:.1f}", f"{build:.2f}x", str(dearer)]
        return out + [f"{1e3 * base.local_build_seconds.mean():.1f}"]

    for group, rows in plain.groupby("group").groups.items():
        table.add_row(*row(group, rows))
    table.add_row(*row("all", plain.index))
    console.print(table)
    console.print("R: 3 rounds of reinsertion; S: spatial splits; R+S: both (quality 'high'). all, closest: the "
                  "gain in mean measured cost (the area's own rays through the local tree, exact rays), %; dearer: "
                  "cases whose all-hits cost rose; build: mean local build time against the plain build's.")


if __name__ == "__main__":
    main()
