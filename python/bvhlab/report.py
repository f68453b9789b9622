"""An experiment's report: report.md with summary tables, and the plots people would rather
look at than read."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def _markdown(df, floatfmt: str = "{:.3f}") -> str:
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        cells = [floatfmt.format(v) if isinstance(v, (float, np.floating)) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def summary_tables(results) -> dict[str, object]:
    """The tables of the report, as DataFrames."""
    r = results
    by_pair = r.groupby("heuristics")[["real_cost_with_fallback", "closest_cost_with_fallback",
                                       "estimated_pah_cost", "real_cost_without_fallback",
                                       "fallback_bvh_cost", "closest_global_cost"]].mean().reset_index()
    groups = r.pivot_table(index=["kind", "case"], columns="heuristics", values="real_cost_with_fallback",
                           aggfunc="mean").reset_index()
    closest = r.pivot_table(index=["kind", "case"], columns="heuristics", values="closest_cost_with_fallback",
                            aggfunc="mean").reset_index()
    errors = r.assign(pah=r.pah_estimate_error.abs() * 100, sah=r.sah_estimate_error.abs() * 100).groupby(
        "kind")[["pah", "sah"]].mean().reset_index().rename(
        columns={"pah": "mean |PAH estimate error| %", "sah": "mean |SAH estimate error| %"})
    verdicts = r.groupby(["heuristics", "verdict"]).size().rename("cases").reset_index()
    return {"Mean cost per heuristic pair": by_pair,
            "All-hits cost (with fallback) per configuration group": groups,
            "Closest-hit cost (with fallback) per configuration group": closest,
            "Estimate error against the measured all-hits cost of the local BVH": errors,
            "Break-even verdicts": verdicts}


def _figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path, dpi: int = 110) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def plot_predicted_vs_measured(results, path: Path) -> Path:
    plt = _figure()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, col, title in [(axes[0], "estimated_pah_cost", "PAH estimate"), (axes[1], "estimated_sah_cost",
                                                                              "SAH estimate")]:
        for label, g in results.groupby("heuristics"):
            ax.scatter(g.real_cost_without_fallback, g[col], label=label, s=18, alpha=0.8)
        lim = [0, max(results.real_cost_without_fallback.max(), results[col].max()) * 1.05]
        ax.plot(lim, lim, color="grey", lw=1, ls="--")
        ax.set_xlabel("measured all-hits cost (local BVH)")
        ax.set_ylabel(title)
        ax.set_title(f"{title} against measurement")
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_cost_per_configuration(results, path: Path) -> Path:
    plt = _figure()
    scenes = list(dict.fromkeys(results.scene))
    pairs = sorted(results.heuristics.unique())
    fig, axes = plt.subplots(len(scenes), 1, figsize=(11, 3.2 * len(scenes)), squeeze=False)
    for ax, scene in zip(axes[:, 0], scenes, strict=True):
        sub = results[results.scene == scene]
        configs = list(dict.fromkeys(sub.kind + " " + sub.case))
        x = np.arange(len(configs))
        width = 0.8 / max(len(pairs), 1)
        for k, pair in enumerate(pairs):
            values = [sub[(sub.kind + " " + sub.case == c) & (sub.heuristics == pair)].real_cost_with_fallback.mean()
                      for c in configs]
            ax.bar(x + k * width, values, width, label=pair)
        ax.set_xticks(x + width * (len(pairs) - 1) / 2, configs, fontsize=8)
        ax.set_ylabel("all-hits cost per ray")
        ax.set_title(scene)
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_overlap(results, path: Path) -> Path | None:
    cols = sorted((c for c in results.columns if re.fullmatch(r"overlapping_pct_\d+", c)),
                  key=lambda c: int(c.rsplit("_", 1)[1]))
    if not cols:
        return None
    plt = _figure()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, culled in [(axes[0], False), (axes[1], True)]:
        use = [c.replace("pct_", "pct_culled_") for c in cols] if culled else cols
        levels = [int(c.rsplit("_", 1)[1]) for c in use]
        for label, g in results.groupby("heuristics"):
            ax.plot(levels, g[use].mean().to_numpy(), marker="o", label=label)
        ax.set_xlabel("level")
        ax.set_ylabel("sibling overlap %")
        ax.set_title("culled to the window" if culled else "projected")
        ax.legend(fontsize=8)
    return _save(fig, path)


def plot_break_even(results, path: Path) -> Path:
    plt = _figure()
    fig, ax = plt.subplots(figsize=(6, 5))
    h_star = results.h_star.clip(-0.5, 1.5)
    for label, g in results.assign(h_star=h_star).groupby("heuristics"):
        ax.scatter(g.h_star, g.h, label=label, s=18, alpha=0.8)
    ax.plot([0, 1], [0, 1], color="grey", lw=1, ls="--")
    ax.set_xlabel("h* (break-even share resolved locally; clipped)")
    ax.set_ylabel("h (measured share resolved locally)")
    ax.set_title("specialise above the diagonal")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_heat_maps(rays, out: Path) -> list[Path]:
    plt = _figure()
    written = []
    for (name, build), g in rays.groupby(["name", "build"], sort=False):
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        hb = ax.hexbin(g.window_x, g.window_y, C=g.closest_cost, gridsize=40, reduce_C_function=np.mean,
                       cmap="magma")
        fig.colorbar(hb, ax=ax, label="mean closest-hit cost")
        ax.set_aspect("equal")
        ax.set_title(f"{name} / {build}")
        ax.set_xlabel("window x")
        ax.set_ylabel("window y")
        written.append(_save(fig, out / f"heatmap_{_safe(name)}_{_safe(build)}.png", dpi=100))
    return written


def write_report(result, out: Path, plots: bool = True) -> list[Path]:
    """report.md and the plots; returns the paths written."""
    images = []
    if plots:
        for fn, name in [(plot_predicted_vs_measured, "predicted_vs_measured.png"),
                         (plot_cost_per_configuration, "cost_per_configuration.png"),
                         (plot_overlap, "overlap_per_level.png"), (plot_break_even, "h_vs_h_star.png")]:
            path = fn(result.results, out / name)
            if path is not None:
                images.append(path)
        if result.rays is not None:
            images += plot_heat_maps(result.rays, out)
    lines = [f"# {result.name}", "", f"{len(result.results)} rows (case x build), run in {result.seconds:.1f} s.",
             "Costs are C_box box tests + C_tri triangle tests per ray; all-hits is the cost model's (and "
             "the paper's \"real cost\"), closest-hit what a renderer pays.", ""]
    for title, table in summary_tables(result.results).items():
        lines += [f"## {title}", "", _markdown(table), ""]
    if images:
        lines += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in images] + [""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return [path, *images]
