"""The published results side by side with a run of experiments/paper.toml, and the study of
what each of the original's behaviours does to them (docs/reproduction.md; `bvhlab reproduce`).

The published tables are the original program's own CSV files (published/SOURCES.md). A
published test is matched to a case and a build of the suite by its name: scene, area kind,
orientation case and variant (_Full PAH+SPFH, _Standard SAH+LSPH, _Facing SAH+SPFH, _Longest
PAH+LSPH for plane areas and, as the original ran them, SAH+SPFH at threshold 0.99 for point
areas; SuzannePlaneOblique_Longest had its own rectangle).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .paper import SWITCHES

PUBLISHED = Path(__file__).parent / "published"

# Our column, the published one.
COLUMNS = {
    "real_cost_without_fallback": "Real cost without fallback",
    "estimated_pah_cost": "Estimated PAH cost",
    "estimated_sah_cost": "Estimated SAH cost",
    "real_cost_with_fallback": "Real cost with fallback",
    "fallback_bvh_cost": "Fallback BVH cost",
    "only_fallback_cost": "Only fallback cost",
    "intersections_with_fallback": "Intersections with fallback",
    "intersections_without_fallback": "Intersections without fallback",
}
# The heuristic pair each published variant names, and the build of the suite that is it.
VARIANTS = {"Full": ("pah+spfh", "pah_spfh"), "Longest": ("pah+lsph", "pah_lsph"),
            "Facing": ("sah+spfh", "sah_spfh"), "Standard": ("sah+lsph", "sah_lsph")}
POINT_LONGEST_BUILD = "point_longest_as_run"
# Scenes that are the very files (or, for the random soups, the very draws) the original used.
HELD = ("suzanne", "cottage", "cottage_walls", "wood", "random100", "random1000")
SCENES = ("random1000", "random100", "cottage_walls", "cottage", "suzanne", "wood", "crowd", "sponza")
CASES = ("parallel", "15", "45", "oblique")


def published():
    """The published tests as a DataFrame: scene, kind, case, variant, pair (the heuristic
    pair it names), build (the suite's build that ran it), case_name (the suite's case), and
    the published figures under our column names."""
    import pandas as pd

    tables = [pd.read_csv(f) for f in sorted(PUBLISHED.glob("*.csv"))]
    p = pd.concat(tables, ignore_index=True)
    rows = []
    for name in p["Scene"]:
        stem, variant = name.rsplit("_", 1)
        flat = stem.replace("_", "").lower()
        scene = next(s for s in SCENES if flat.startswith(s.replace("_", "")))
        rest = flat[len(scene.replace("_", "")):]
        kind = "plane" if rest.startswith("plane") else "point"
        case = rest[len(kind):]
        if case not in CASES:
            raise ValueError(f"published test {name!r}: unknown case {case!r}")
        pair, build = VARIANTS[variant]
        case_name = f"{scene}-{kind}-{case}"
        if variant == "Longest" and kind == "point":  # what the original ran under that name
            build, pair = POINT_LONGEST_BUILD, "sah+spfh 0.99 (named pah+lsph)"
        if variant == "Longest" and case_name == "suzanne-plane-oblique":
            case_name += "-longest"
        rows.append({"test": name, "scene": scene, "kind": kind, "case": case, "variant": variant, "pair": pair,
                     "build": build, "case_name": case_name})
    out = pd.DataFrame(rows)
    for ours, theirs in COLUMNS.items():
        out[ours] = p[theirs].to_numpy(dtype=np.float64)
    return out


def compare(results):
    """Each published test beside the run's row (`results`: a results.csv DataFrame of the
    suite): for every figure, ours, the published one and their ratio (`<column>_ratio`), and
    `held` (a scene that is the original's own)."""
    pub = published()
    ours = results[["name", "build", *COLUMNS]].rename(columns={"name": "case_name"})
    m = pub.merge(ours, on=["case_name", "build"], how="inner", suffixes=("_published", ""))
    for c in COLUMNS:
        m[f"{c}_ratio"] = m[c] / m[f"{c}_published"]
    m["held"] = m["scene"].isin(HELD)
    return m


def summary(matched, column: str = "real_cost_without_fallback"):
    """Per area kind and heuristic pair, over the held scenes: the cases, the median ratio of
    `column` (ours over published) and the smallest and largest."""
    held = matched[matched.held]
    g = held.groupby(["kind", "pair"])[f"{column}_ratio"]
    return g.agg(cases="size", median="median", low="min", high="max").reset_index()


def plot_comparison(matched, path=None):
    """Ours against the published figure, one point a test, for the all-hits cost and the PAH
    estimate (log-log; the diagonal is agreement): held scenes filled, the others hollow.
    Returns the matplotlib Figure, written to `path` when given."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4.6), layout="constrained")
    for ax, (column, title) in zip(fig.subplots(1, 2), (("real_cost_without_fallback", "all-hits cost"),
                                                        ("estimated_pah_cost", "PAH estimate")), strict=True):
        for held, style in ((True, {}), (False, {"facecolors": "none"})):
            for kind, colour in (("plane", "tab:blue"), ("point", "tab:orange")):
                g = matched[(matched.held == held) & (matched.kind == kind)]
                ax.scatter(g[f"{column}_published"], g[column], s=14, edgecolors=colour,
                           label=f"{kind}, {'held' if held else 'other scenes'}",
                           **({"color": colour} | style))
        lo = max(1e-3, min(matched[f"{column}_published"].min(), matched[column].min()))
        hi = max(matched[f"{column}_published"].max(), matched[column].max())
        ax.plot([lo, hi], [lo, hi], color="grey", lw=0.8)
        ax.set(xscale="log", yscale="log", xlabel=f"published {title}", ylabel=f"paper mode {title}", title=title)
        ax.legend(fontsize=8)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def switch_overrides(off: str | None) -> list[str]:
    """--set overrides of paper mode with one switch (or none) turned off."""
    sets = ['builds.*.compat="paper"']
    if off is not None:
        if off not in SWITCHES:
            raise ValueError(f"unknown switch {off!r} (known: {', '.join(SWITCHES)})")
        sets.append(f"builds.*.{off}=false")
    return sets


def _spread(ratios) -> str:
    """A column of ratios as "median (smallest-largest)"."""
    return f"{ratios.median():.3f} ({ratios.min():.2f}-{ratios.max():.2f})" if len(ratios) else "-"


def _three_way(lines, paper, exact, keys, order=None):
    """Rows of the mean all-hits cost, published / paper mode / exact, per pair, for each group
    of `paper` by `keys` (in `order`, a sort key of the group's key, when given)."""
    pairs = sorted(set(paper.pair))
    lines.append("| " + " | ".join(keys) + " | " + " | ".join(pairs) + " |")
    lines.append("|" + "---|" * (len(keys) + len(pairs)))
    groups = sorted(paper.groupby(keys), key=lambda kv: order(kv[0])) if order else paper.groupby(keys)
    for key, g in groups:
        cells = []
        for pair in pairs:
            h = g[g.pair == pair]
            if h.empty:
                cells.append("-")
                continue
            e = h
            if exact is not None:
                e = exact[exact.pair == pair]
                for k, v in zip(keys, key, strict=True):
                    e = e[e[k] == v]
            cells.append(f"{h.real_cost_without_fallback_published.mean():.1f} / "
                         f"{h.real_cost_without_fallback.mean():.1f} / {e.real_cost_without_fallback.mean():.1f}")
        lines.append("| " + " | ".join(str(v) for v in key) + " | " + " | ".join(cells) + " |")


def study_markdown(runs: dict[str, object], rays: int) -> str:
    """Markdown tables of a study: `runs` maps a configuration ("paper", "exact", or a switch
    name for paper mode with that switch off) to its results DataFrame."""
    matched = {label: compare(results) for label, results in runs.items()}
    paper, exact = matched["paper"], matched.get("exact")
    lines = []
    lines.append("### Paper mode against the published tables (held scenes)\n")
    lines.append("Median ratio, ours over published, with the smallest and largest, per area kind and "
                 f"heuristic pair ({rays} rays a case).\n")
    lines.append("| kind | pair | cases | all-hits cost | PAH estimate | SAH estimate | with fallback | fallback BVH |")
    lines.append("|---|---|---|---|---|---|---|---|")
    cols = ["real_cost_without_fallback", "estimated_pah_cost", "estimated_sah_cost", "real_cost_with_fallback",
            "fallback_bvh_cost"]
    for (kind, pair), g in paper[paper.held].groupby(["kind", "pair"]):
        cells = [_spread(g[f"{c}_ratio"]) for c in cols]
        lines.append(f"| {kind} | {pair} | {len(g)} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("### Each switch turned off alone (held scenes, all pairs)\n")
    lines.append("Median ratio to the published figure (smallest-largest) of the all-hits cost and the PAH "
                 "estimate; `exact` is bvhlab's own model, every switch off.\n")
    lines.append("| configuration | all-hits cost | PAH estimate |")
    lines.append("|---|---|---|")
    for label, m in matched.items():
        name = {"paper": "paper mode (every switch on)", "exact": "exact (every switch off)"}.get(
            label, f"paper mode, `{label}` off")
        held = m[m.held]
        lines.append(f"| {name} | {_spread(held.real_cost_without_fallback_ratio)} | "
                     f"{_spread(held.estimated_pah_cost_ratio)} |")
    lines.append("")
    lines.append("### The published conclusions under each configuration (held scenes)\n")
    lines.append("Mean all-hits cost (real cost without fallback) by area kind and pair; the last two columns "
                 "are PAH+SPFH over SAH+LSPH (the paper's heuristics over the standard ones).\n")
    groups = sorted({(k, p) for k, p in zip(paper.kind, paper.pair, strict=True)})
    lines.append("| configuration | " + " | ".join(f"{k} {p}" for k, p in groups)
                 + " | plane PAH+SPFH / SAH+LSPH | point PAH+SPFH / SAH+LSPH |")
    lines.append("|---|" + "---|" * (len(groups) + 2))

    def conclusions(name, m, column):
        means = m[m.held].groupby(["kind", "pair"])[column].mean()
        cells = [f"{means.get((k, p), float('nan')):.1f}" for k, p in groups]
        for kind in ("plane", "point"):
            a, b = means.get((kind, "pah+spfh")), means.get((kind, "sah+lsph"))
            cells.append(f"{a / b:.2f}" if a is not None and b else "-")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")

    conclusions("published", paper, "real_cost_without_fallback_published")
    for label, m in matched.items():
        name = {"paper": "paper mode", "exact": "exact"}.get(label, f"`{label}` off")
        conclusions(name, m, "real_cost_without_fallback")
    lines.append("")
    lines.append("### Mean all-hits cost and PAH estimate by pair (held scenes)\n")
    lines.append("| kind | pair | published cost | paper cost | exact cost | published PAH est. | paper PAH est. | "
                 "exact PAH est. |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for (kind, pair), g in paper[paper.held].groupby(["kind", "pair"]):
        e = exact[exact.held & (exact.kind == kind) & (exact.pair == pair)] if exact is not None else g
        lines.append(f"| {kind} | {pair} | {g.real_cost_without_fallback_published.mean():.1f} | "
                     f"{g.real_cost_without_fallback.mean():.1f} | {e.real_cost_without_fallback.mean():.1f} | "
                     f"{g.estimated_pah_cost_published.mean():.1f} | {g.estimated_pah_cost.mean():.1f} | "
                     f"{e.estimated_pah_cost.mean():.1f} |")
    lines.append("")
    lines.append("### By configuration group: mean all-hits cost, published / paper mode / exact (held scenes)\n")
    _three_way(lines, paper[paper.held], exact[exact.held] if exact is not None else None, ["kind", "case"],
               order=lambda key: (key[0], CASES.index(key[1])))
    lines.append("")
    lines.append("### By scene: mean all-hits cost, published / paper mode / exact\n")
    _three_way(lines, paper, exact, ["scene", "kind"])
    return "\n".join(lines) + "\n"
