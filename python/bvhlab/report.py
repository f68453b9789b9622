"""An experiment's report, written into its run directory: report.md answers the comparison it
exists for (per-case cost ratios of each build against its baseline, wins and losses per
configuration group, geometric means, the largest gains and losses), then summary tables and
plots, split by sweep point.

Every `plot_*` returns a matplotlib Figure and writes it only when given a path; none touches
pyplot's state or the backend, so they show inline in a notebook."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ALL_HITS, CLOSEST, ANY = "real_cost_with_fallback", "closest_cost_with_fallback", "any_cost_with_fallback"
QUERIES = {ALL_HITS: "all-hits", CLOSEST: "closest-hit", ANY: "any-hit"}
GROUP = ["kind", "case"]  # a configuration group: the area's kind and the case's label


# ---------------------------------------------------------------------------------------------
# Tables


def markdown(df, floatfmt: str = "{:.3f}") -> str:
    """A well-formed Markdown table: one header row, one separator, one row per record, every
    row with as many cells as the header, `|` in any cell escaped."""
    def cell(v) -> str:
        text = floatfmt.format(v) if isinstance(v, (float, np.floating)) else str(v)
        return text.replace("|", "\\|").replace("\n", " ")

    cols = [" ".join(map(str, c)).strip() if isinstance(c, tuple) else str(c) for c in df.columns]
    lines = ["| " + " | ".join(cell(c) for c in cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(cell(v) for v in row) + " |")
    return "\n".join(lines)


def sweep_columns(results) -> list[str]:
    return [c for c in results.columns if c.startswith("sweep_")]


def sweep_points(results) -> list[tuple[dict, object]]:
    """(point, its rows) for each sweep point, in order; one ({}, results) without a sweep."""
    cols = sweep_columns(results)
    if not cols:
        return [({}, results)]
    return [(dict(zip(cols, key if isinstance(key, tuple) else (key,), strict=True)), rows)
            for key, rows in results.groupby(cols, sort=False, dropna=False)]


def point_label(point: dict) -> str:
    return ", ".join(f"{k.removeprefix('sweep_')} = {v}" for k, v in point.items())


def default_pairs(results) -> list[tuple[str, str]]:
    """(build, baseline) pairs: each build whose local heuristic is not SAH (for all or closest
    hits) against the first build with SAH and the same orientation policy."""
    builds = list(dict.fromkeys(zip(results.build, results.heuristics, strict=True)))
    pairs = []
    for build, label in builds:
        heuristic, _, orientation = label.partition("+")
        orientation = orientation.removesuffix("/closest")  # a tree for closest hits: against SAH's
        if heuristic == "sah":
            continue
        baseline = next((b for b, other in builds if other == f"sah+{orientation}"), None)
        if baseline is not None:
            pairs.append((build, baseline))
    return pairs


def ratios(results, build: str, baseline: str):
    """Per case (and sweep point): the build's all-hits, closest-hit and any-hit cost over the
    baseline's."""
    keys = ["scene", *GROUP, "name", *sweep_columns(results)]
    a = results[results.build == build].set_index(keys)
    b = results[results.build == baseline].set_index(keys)
    both = a.index.intersection(b.index)
    out = b.loc[both, []].copy()
    for column, query in QUERIES.items():
        out[f"{query} ratio"] = a.loc[both, column] / b.loc[both, column]
    return out.reset_index()


def geometric_mean(values) -> float:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values) & (values > 0)]
    return float(np.exp(np.log(values).mean())) if len(values) else np.nan


def group_summary(table) -> object:
    """Per configuration group and over all: cases, and per query the wins (ratio < 1), losses
    (> 1), ties and the geometric mean of the ratios."""
    import pandas as pd

    def summarise(rows, label):
        out = {"kind": label[0], "case": label[1], "cases": len(rows)}
        for query in QUERIES.values():
            r = rows[f"{query} ratio"]
            out[f"{query} wins"] = int((r < 1).sum())
            out[f"{query} losses"] = int((r > 1).sum())
            out[f"{query} ties"] = int((r == 1).sum())
            out[f"{query} geomean"] = geometric_mean(r)
        return out

    rows = [summarise(g, key) for key, g in table.groupby(GROUP, sort=False)]
    rows.append(summarise(table, ("all", "")))
    return pd.DataFrame(rows)


def extremes(table, query: str = "closest-hit", n: int = 3) -> object:
    """The (up to) n cases with the largest gains (ratio below 1) and the n with the largest
    losses (above 1) of a query's ratio."""
    import pandas as pd

    column = f"{query} ratio"
    ranked = table.dropna(subset=[column]).sort_values(column)
    gains = ranked[ranked[column] < 1].head(n).assign(outcome="gain")
    losses = ranked[ranked[column] > 1].tail(n).iloc[::-1].assign(outcome="loss")
    return pd.concat([gains, losses])[["outcome", "scene", *GROUP, "name", *sweep_columns(table),
                                       *(f"{q} ratio" for q in QUERIES.values())]]


def comparison_text(build: str, baseline: str, table) -> list[str]:
    """The answer in words: how much cheaper or dearer, how often, per query."""
    lines = []
    for query in QUERIES.values():
        r = table[f"{query} ratio"]
        g = geometric_mean(r)
        if not np.isfinite(g):
            continue
        change = f"{(1 - g) * 100:.1f}% cheaper" if g < 1 else f"{(g - 1) * 100:.1f}% dearer"
        lines.append(f"- {query} cost: `{build}` is {change} than `{baseline}` (geometric mean of the per-case "
                     f"ratios {g:.3f}); it wins {int((r < 1).sum())} of {len(r)} cases and loses "
                     f"{int((r > 1).sum())}.")
    return lines


def summary_tables(results) -> dict[str, object]:
    """The other tables of the report, as DataFrames (per scene: means never mix scenes)."""
    r = results
    by_pair = r.groupby(["scene", "heuristics"])[[ALL_HITS, CLOSEST, "estimated_pah_cost",
                                                  "real_cost_without_fallback", "fallback_bvh_cost",
                                                  "closest_global_cost"]].mean().reset_index()
    groups = r.pivot_table(index=["scene", *GROUP], columns="heuristics", values=ALL_HITS,
                           aggfunc="mean").reset_index()
    closest = r.pivot_table(index=["scene", *GROUP], columns="heuristics", values=CLOSEST,
                            aggfunc="mean").reset_index()
    errors = r.assign(pah=r.pah_estimate_error.abs() * 100, sah=r.sah_estimate_error.abs() * 100).groupby(
        "kind")[["pah", "sah"]].mean().reset_index().rename(
        columns={"pah": "mean abs PAH estimate error %", "sah": "mean abs SAH estimate error %"})
    verdicts = r.groupby(["heuristics", "verdict"]).size().rename("cases").reset_index()
    return {"Mean cost per heuristic pair, per scene": by_pair,
            "All-hits cost (with fallback) per configuration group": groups,
            "Closest-hit cost (with fallback) per configuration group": closest,
            "Estimate error against the measured all-hits cost of the local BVH": errors,
            "Break-even verdicts": verdicts}


# ---------------------------------------------------------------------------------------------
# Plots


def _figure(*args, **kwargs):
    """A Figure of its own (not pyplot's), so that no backend or global state changes."""
    from matplotlib.figure import Figure

    return Figure(*args, layout="constrained", **kwargs)


def _done(fig, path, dpi: int = 110):
    if path is not None:
        fig.savefig(path, dpi=dpi)
    return fig


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(name))


def plot_comparison(results, pairs=None, path=None):
    """Per configuration group, each case's cost ratio of a build over its baseline (a dot;
    below 1 the build wins) and their geometric mean (a bar), for all-hits, closest-hit and
    any-hit cost."""
    pairs = pairs or default_pairs(results)
    fig = _figure(figsize=(16, 2.2 + 2.6 * max(len(pairs), 1)))
    axes = fig.subplots(max(len(pairs), 1), len(QUERIES), squeeze=False)
    for row, (build, baseline) in zip(axes, pairs or [(None, None)], strict=True):
        if build is None:
            for ax in row:
                ax.text(0.5, 0.5, "no build to compare with a baseline", ha="center", va="center")
                ax.set_axis_off()
            continue
        table = ratios(results, build, baseline)
        groups = list(dict.fromkeys(zip(table.kind, table.case, strict=True)))
        for ax, query in zip(row, QUERIES.values(), strict=True):
            for x, (kind, case) in enumerate(groups):
                r = table[(table.kind == kind) & (table.case == case)][f"{query} ratio"].to_numpy()
                ax.bar(x, geometric_mean(r) - 1, bottom=1, color="#9ecae1", width=0.6)
                jitter = np.linspace(-0.2, 0.2, len(r)) if len(r) > 1 else np.zeros(1)
                ax.scatter(x + jitter, r, s=14, color=np.where(r < 1, "#1a9850", "#d73027"), zorder=3)
                wins = int((r < 1).sum())
                ax.annotate(f"{wins}/{len(r)}", (x, 1), xytext=(0, -12), textcoords="offset points",
                            ha="center", fontsize=7)
            ax.axhline(1, color="grey", lw=1)
            ax.set_xticks(range(len(groups)), [f"{k} {c}" for k, c in groups], fontsize=8, rotation=20)
            ax.set_ylabel(f"{query} cost ratio")
            ax.set_title(f"{build} / {baseline}: {query} (wins/cases below the line)", fontsize=9)
    return _done(fig, path)


def plot_predicted_vs_measured(results, path=None):
    """The all-hits estimates (PAH, SAH) and, where the run has them, the closest- and any-hit
    estimates (the visibility's cell rays traced) against the measured costs of the local BVH."""
    panels = [("estimated_pah_cost", "real_cost_without_fallback", "PAH estimate", "all-hits"),
              ("estimated_sah_cost", "real_cost_without_fallback", "SAH estimate", "all-hits")]
    if "estimated_closest_cost" in results and results.estimated_closest_cost.notna().any():
        panels.append(("estimated_closest_cost", "closest_cost_without_fallback", "closest-hit estimate",
                       "closest-hit"))
    if "estimated_any_cost" in results and results.estimated_any_cost.notna().any():
        panels.append(("estimated_any_cost", "any_cost_without_fallback", "any-hit estimate", "any-hit"))
    fig = _figure(figsize=(5.5 * len(panels), 4.5))
    axes = fig.subplots(1, len(panels))
    for ax, (col, measured, title, query) in zip(axes, panels, strict=True):
        for label, g in results.groupby("heuristics"):
            ax.scatter(g[measured], g[col], label=label, s=18, alpha=0.8)
        lim = [0, max(results[measured].max(), results[col].max()) * 1.05]
        ax.plot(lim, lim, color="grey", lw=1, ls="--")
        ax.set_xlabel(f"measured {query} cost (local BVH)")
        ax.set_ylabel(title)
        ax.set_title(f"{title} against measurement")
        ax.legend(fontsize=8)
    return _done(fig, path)


def plot_cost_per_configuration(results, path=None):
    scenes = list(dict.fromkeys(results.scene))
    pairs = sorted(results.heuristics.unique())
    fig = _figure(figsize=(11, 3.2 * len(scenes)))
    axes = fig.subplots(len(scenes), 1, squeeze=False)
    for ax, scene in zip(axes[:, 0], scenes, strict=True):
        sub = results[results.scene == scene]
        configs = list(dict.fromkeys(sub.kind + " " + sub.case))
        x = np.arange(len(configs))
        width = 0.8 / max(len(pairs), 1)
        for k, pair in enumerate(pairs):
            values = [sub[(sub.kind + " " + sub.case == c) & (sub.heuristics == pair)][ALL_HITS].mean()
                      for c in configs]
            ax.bar(x + k * width, values, width, label=pair)
        ax.set_xticks(x + width * (len(pairs) - 1) / 2, configs, fontsize=8)
        ax.set_ylabel("all-hits cost per ray")
        ax.set_title(scene)
        ax.legend(fontsize=8)
    return _done(fig, path)


def plot_overlap(results, path=None):
    """Sibling overlap per level (None when the run recorded no levels)."""
    from matplotlib.ticker import MaxNLocator

    cols = sorted((c for c in results.columns if re.fullmatch(r"overlapping_pct_\d+", c)),
                  key=lambda c: int(c.rsplit("_", 1)[1]))
    if not cols:
        return None
    fig = _figure(figsize=(11, 4))
    axes = fig.subplots(1, 2)
    for ax, culled in [(axes[0], False), (axes[1], True)]:
        use = [c.replace("pct_", "pct_culled_") for c in cols] if culled else cols
        levels = [int(c.rsplit("_", 1)[1]) for c in use]
        for label, g in results.groupby("heuristics"):
            ax.plot(levels, g[use].mean().to_numpy(), marker="o", label=label)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("level")
        ax.set_ylabel("sibling overlap %")
        ax.set_title("culled to the window" if culled else "projected")
        ax.legend(fontsize=8)
    return _done(fig, path)


def plot_break_even(results, path=None):
    """Left: h against h*, each case a dot, with h* = -inf (pays whatever falls back) and
    h* = +inf (no share answered locally pays) drawn in bands of their own; specialising pays
    above the diagonal. Right: the speed-up the measured costs predict (global over specialised
    closest-hit cost), per case."""
    fig = _figure(figsize=(12, 4.8))
    left, right = fig.subplots(1, 2, width_ratios=[1.2, 1])
    lo_band, hi_band = (-0.75, -0.45), (1.45, 1.75)
    left.axvspan(*lo_band, color="#e5f5e0")
    left.axvspan(*hi_band, color="#fee0d2")
    left.text(np.mean(lo_band), 1.06, "h* = -inf\n(always pays)", ha="center", fontsize=7)
    left.text(np.mean(hi_band), 1.06, "h* = +inf\n(never pays)", ha="center", fontsize=7)
    left.plot([0, 1], [0, 1], color="grey", lw=1, ls="--")
    for k, (label, g) in enumerate(results.groupby("heuristics")):
        h_star = g.h_star.to_numpy(dtype=np.float64)
        spread = np.linspace(-0.1, 0.1, len(g)) if len(g) > 1 else np.zeros(1)
        x = np.where(np.isposinf(h_star), np.mean(hi_band) + spread,
                     np.where(np.isneginf(h_star), np.mean(lo_band) + spread, np.clip(h_star, -0.4, 1.4)))
        left.scatter(x, g.h, label=label, s=18, alpha=0.8, color=f"C{k}")
        global_over_special = g.closest_global_cost / g[CLOSEST]
        right.scatter(np.full(len(g), k) + spread * 2, global_over_special, s=18, alpha=0.8, color=f"C{k}")
    left.set_xlim(-0.8, 1.8)
    left.set_ylim(-0.05, 1.2)
    left.set_xlabel("h* (break-even share answered locally; finite values clipped to [-0.4, 1.4])")
    left.set_ylabel("h (measured share answered locally)")
    left.set_title("specialise above the diagonal", fontsize=9)
    left.legend(fontsize=8, loc="lower right")
    labels = sorted(results.heuristics.unique())
    right.axhline(1, color="grey", lw=1)
    right.set_xticks(range(len(labels)), labels, fontsize=8)
    right.set_ylabel("global / specialised closest-hit cost")
    right.set_title("predicted speed-up of the specialised scene (above 1 pays)", fontsize=9)
    return _done(fig, path)


def _cell_means(g, edges_x, edges_y, column: str):
    total, _, _ = np.histogram2d(g.window_x, g.window_y, bins=(edges_x, edges_y), weights=g[column])
    count, _, _ = np.histogram2d(g.window_x, g.window_y, bins=(edges_x, edges_y))
    with np.errstate(invalid="ignore", divide="ignore"):
        return (total / count).T  # rows: y


def plot_heat_maps(rays, name: str, point: dict | None = None, pairs=None, path=None, column: str = "closest_cost",
                   cells: int = 40):
    """One case's mean per-ray cost over the window: a panel per build on one shared colour
    scale (top row), and for each (build, baseline) pair the difference build - baseline
    (bottom row; diverging, blue where the build is cheaper). Pairs default to each build
    against the first."""
    from matplotlib.colors import TwoSlopeNorm

    rows = rays[rays.name == name]
    for key, value in (point or {}).items():
        rows = rows[rows[key] == value]
    builds = list(dict.fromkeys(rows.build))
    pairs = [(b, a) for b, a in (pairs or [(b, builds[0]) for b in builds[1:]]) if b in builds and a in builds]
    ex = np.linspace(rows.window_x.min(), rows.window_x.max(), cells + 1)
    ey = np.linspace(rows.window_y.min(), rows.window_y.max(), cells + 1)
    maps = {b: _cell_means(rows[rows.build == b], ex, ey, column) for b in builds}
    finite = np.concatenate([m[np.isfinite(m)] for m in maps.values()]) if maps else np.zeros(0)
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    width = max(len(builds), len(pairs), 1)
    fig = _figure(figsize=(3.3 * width + 1.2, 3.3 * (2 if pairs else 1)))
    axes = fig.subplots(2 if pairs else 1, width, squeeze=False)
    extent = (ex[0], ex[-1], ey[0], ey[-1])
    for ax in axes.flat:
        ax.set_axis_off()
    image = None
    for ax, b in zip(axes[0], builds, strict=False):
        ax.set_axis_on()
        image = ax.imshow(maps[b], origin="lower", extent=extent, vmin=vmin, vmax=vmax, cmap="magma")
        ax.set_title(b, fontsize=9)
    if image is not None:
        fig.colorbar(image, ax=axes[0].tolist(), label=f"mean {column.replace('_', ' ')}", shrink=0.85)
    spans = [np.nanmax(np.abs(maps[b] - maps[a])) for b, a in pairs if np.isfinite(maps[b] - maps[a]).any()]
    span = max(float(max(spans)) if spans else 1.0, 1e-9)
    shown = None
    for ax, (b, a) in zip(axes[1] if pairs else [], pairs, strict=False):
        ax.set_axis_on()
        shown = ax.imshow(maps[b] - maps[a], origin="lower", extent=extent, cmap="RdBu_r",
                          norm=TwoSlopeNorm(0.0, -span, span))
        ax.set_title(f"{b} - {a}", fontsize=9)
    if shown is not None:
        fig.colorbar(shown, ax=axes[1].tolist(), label="difference (blue: cheaper)", shrink=0.85)
    fig.suptitle(f"{name}: window x (right), window y (up)" + (f"; {point_label(point)}" if point else ""),
                 fontsize=10)
    return _done(fig, path)


# ---------------------------------------------------------------------------------------------
# report.md


def write_report(result, out: Path, plots: bool = True) -> list[Path]:
    """report.md and the plots, per sweep point; returns the paths written."""
    images, lines = [], [f"# {result.name}", "",
                         f"{len(result.results)} rows (case x build), run in {result.seconds:.1f} s"
                         + (f" ({result.computed} measured; sweep points share what they leave unchanged)."
                            if getattr(result, "computed", 0) and result.computed < len(result.results) else "."),
                         "Costs are C_box box tests + C_tri triangle tests per ray; all-hits is the cost model's (and "
                         "the paper's \"real cost\"), closest-hit what a renderer pays, any-hit what a shadow ray "
                         "does. A ratio is a build's cost over its baseline's on the same case: below 1 the build "
                         "wins.", ""]
    points = sweep_points(result.results)
    for k, (point, rows) in enumerate(points):
        suffix = f"-p{k}" if len(points) > 1 else ""
        if point:
            lines += [f"# Sweep point {k}: {point_label(point)}", ""]
        pairs = list(getattr(result, "compare", []) or []) or default_pairs(rows)
        for build, baseline in pairs:
            table = ratios(rows, build, baseline)
            lines += [f"## {build} against {baseline}", "", *comparison_text(build, baseline, table), "",
                      "Per configuration group (wins: cases where the build is cheaper):", "",
                      markdown(group_summary(table)), "", "Largest closest-hit gains and losses:", "",
                      markdown(extremes(table)), ""]
        for title, table in summary_tables(rows).items():
            lines += [f"## {title}", "", markdown(table), ""]
        if plots:
            figures = [(plot_comparison(rows, pairs), "comparison"),
                       (plot_predicted_vs_measured(rows), "predicted_vs_measured"),
                       (plot_cost_per_configuration(rows), "cost_per_configuration"),
                       (plot_overlap(rows), "overlap_per_level"), (plot_break_even(rows), "h_vs_h_star")]
            if result.rays is not None:
                names = list(dict.fromkeys(rows.name))
                figures += [(plot_heat_maps(result.rays, n, point, pairs), f"heatmap_{_safe(n)}") for n in names]
            written = []
            for fig, stem in figures:
                if fig is not None:
                    written.append(out / f"{stem}{suffix}.png")
                    fig.savefig(written[-1], dpi=110)
            images += written
            lines += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in written] + [""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return [path, *images]
