"""The `bvhlab` command line: `bvhlab --help` is its manual."""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, SpinnerColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from . import _core, isa
from . import rays as R
from .bvh import Bvh, Hits, build_bvh
from .errors import RayError
from .mesh import load_mesh, scene_path
from .render import shade, write_png

app = typer.Typer(help="Build, trace and study BVHs specialised to known ray distributions.",
                  no_args_is_help=True, pretty_exceptions_enable=False)
console = Console()
CHUNK = 1 << 16


class Quiet:
    enabled = False


@contextmanager
def _progress():
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), BarColumn(),
                  TextColumn("{task.completed}/{task.total}"),
                  TimeElapsedColumn(), console=console, transient=True, disable=Quiet.enabled) as progress:
        yield progress


def _fail(message: str) -> None:
    # The message quotes the user's input (file names, keys, values): never read it as markup.
    console.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)
    raise typer.Exit(1)


def _trace(bvh: Bvh, rays: np.ndarray, mode: str, stats: bool, threads: int | None, progress: Progress) -> Hits:
    task = progress.add_task(f"tracing {len(rays):,} rays ({mode})", total=len(rays))
    parts = []
    for start in range(0, len(rays), CHUNK):
        parts.append(bvh.intersect(rays[start:start + CHUNK], mode=mode, stats=stats, threads=threads))
        progress.advance(task, len(parts[-1]))
    return Hits.concat(parts) if parts else bvh.intersect(rays, mode=mode, stats=stats, threads=threads)


def _load(mesh_path: Path, progress: Progress):
    task = progress.add_task(escape(f"loading {mesh_path.name}"), total=None)
    mesh = load_mesh(mesh_path)
    progress.remove_task(task)
    return mesh


def _load_and_build(mesh_path: Path, threads: int | None, progress: Progress):
    mesh = _load(mesh_path, progress)
    task = progress.add_task(f"building BVH over {mesh.triangle_count:,} triangles", total=None)
    bvh = build_bvh(mesh, threads=threads)
    progress.remove_task(task)
    return mesh, bvh


def _summary(mesh, bvh: Bvh) -> Table:
    lo, hi = mesh.bounds
    table = Table(show_header=False, box=None)
    for key, value in [
        ("mesh", escape(mesh.name)),
        ("triangles", f"{mesh.triangle_count:,} ({mesh.triangle_count - bvh.triangle_count:,} degenerate)"),
        ("bounds", f"[{lo[0]:.4g}, {lo[1]:.4g}, {lo[2]:.4g}] .. [{hi[0]:.4g}, {hi[1]:.4g}, {hi[2]:.4g}]"),
        ("build time", f"{bvh.build_seconds * 1e3:.1f} ms"),
        ("binary tree", f"{bvh.node_count:,} nodes, {bvh.leaf_count:,} leaves, depth {bvh.depth}, "
                        f"SAH cost {bvh.cost(tree='binary'):.2f}"),
        ("traced tree", f"width {bvh.width}: {bvh.traced_node_count:,} nodes, {bvh.traced_leaf_count:,} leaves, "
                        f"SAH cost {bvh.cost():.2f} (C_box {bvh.c_box:g}, C_tri {bvh.c_tri:g})"),
        ("memory", f"{bvh.memory_bytes / 2**20:.2f} MiB"),
        ("compiled for", f"{_core.ISA} (cores this CPU runs: {', '.join(isa.available())})"),
    ]:
        table.add_row(f"[bold]{key}[/]", value)
    return table


@app.command()
def info(mesh: Path = typer.Argument(..., help="mesh file (OBJ, PLY, STL, OFF, glTF, GLB; optionally .gz)"),
         threads: int = typer.Option(None, help="build threads (default: all cores)")) -> None:
    """Build a SAH BVH over MESH and describe it."""
    try:
        with _progress() as progress:
            m, bvh = _load_and_build(mesh, threads, progress)
    except (OSError, ValueError, TypeError) as e:
        _fail(str(e))
    console.print(_summary(m, bvh))


HIT_FILE_SUFFIXES = (".npz", ".parquet")


def _write_hits(hits, out: Path) -> None:
    """OUT.npz (one array per field) or OUT.parquet (a column per field)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".parquet":
        hits.to_frame().to_parquet(out, index=False)
    else:
        np.savez(out, **hits.arrays())


def _area_rays(area_ref: str, count: int, seed: int, jitter_deg: float):
    """The area FILE.toml:NAME names (an experiment file's [areas.NAME]) and its rays."""
    from .area import area_from_spec
    from .experiment import read_area

    file, sep, name = area_ref.rpartition(":")
    if not sep or not file or not name:
        raise ValueError(f"--area {area_ref!r}: expected FILE.toml:NAME (an area of an experiment file)")
    area = area_from_spec(read_area(file, name))
    return area, area.sample_rays(count, seed=seed, jitter_deg=jitter_deg)


@app.command()
def trace(mesh: Path = typer.Argument(..., help="mesh file"),
          rays: Path = typer.Option(None, "--rays", help="rays: (n, 8) .npy (ox oy oz tmin dx dy dz tmax, any "
                                                         "float dtype) or .parquet with those columns"),
          area: str = typer.Option(None, "--area", help="trace an area's own rays instead: FILE.toml:NAME, "
                                                        "the area NAME of an experiment file"),
          count: int = typer.Option(100_000, min=1, help="with --area: how many rays"),
          seed: int = typer.Option(0, help="with --area: the rays' seed"),
          jitter_deg: float = typer.Option(0.0, "--jitter-deg", min=0, max=90,
                                           help="with --area: tilt each ray by up to this angle"),
          specialise: bool = typer.Option(True, "--specialise/--global", help="with --area: trace through a "
                                          "scene specialised to the area (the same answers)"),
          out: Path = typer.Option(..., "--out", help="hits: .npz (t, prim, u, v and counters with --stats) "
                                                      "or .parquet (a column each)"),
          mode: str = typer.Option("closest", help="closest, any or all"),
          stats: bool = typer.Option(False, "--stats", help="also write per-ray traversal counters and cost"),
          threads: int = typer.Option(None, help="threads (default: all cores)")) -> None:
    """Trace rays through MESH (the rays of a file, or an influence area's own) and write the hits."""
    source = str(rays) if rays is not None else str(area)
    try:
        if (rays is None) == (area is None):
            raise ValueError("give the rays: --rays FILE (.npy or .parquet) or --area FILE.toml:NAME, not both")
        if out.suffix.lower() not in HIT_FILE_SUFFIXES:
            raise ValueError(f"--out {out}: expected a .npz or .parquet file")
        with _progress() as progress:
            if rays is not None:
                batch = R.load_rays(rays)
            else:
                the_area, batch = _area_rays(area, count, seed, jitter_deg)
            if area is not None and specialise:  # the scene builds its own global BVH
                from .scene import Scene

                m = _load(mesh, progress)
                task = progress.add_task(f"tracing {len(batch):,} rays through a specialised scene", total=None)
                scene = Scene(m, [the_area], threads=threads)
                start = time.perf_counter()
                hits = scene.trace(batch, mode=mode, stats=stats, threads=threads)
                progress.remove_task(task)
            else:
                m, bvh = _load_and_build(mesh, threads, progress)
                start = time.perf_counter()
                hits = _trace(bvh, batch, mode, stats, threads, progress)
            seconds = time.perf_counter() - start
    except RayError as e:
        _fail(str(e) if str(e).startswith(str(source)) else f"{source}: {e}")
    except (OSError, ValueError, TypeError) as e:
        _fail(str(e))
    _write_hits(hits, out)
    console.print(escape(f"{len(hits):,} rays, {hits.hit.mean() * 100 if len(hits) else 0:.1f}% hit, "
                         f"{len(hits) / max(seconds, 1e-9) / 1e6:.2f} Mrays/s -> {out}"), soft_wrap=True)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, (int, float, np.integer, np.floating)):
        return repr(float(v)) if isinstance(v, (float, np.floating)) else str(int(v))
    return json.dumps(str(v))  # a TOML basic string


def write_specialised(out: Path, mesh_path: Path, mesh_name: str, scene, rays: np.ndarray, source: str) -> Path:
    """The kept areas of Scene.from_rays as an experiment file (and each area's rays as a .npy
    beside it) that `bvhlab run` and `bvhlab view` take. When none is kept, the candidates that
    meet the mesh are written instead, to study why they do not pay."""
    import re

    out.mkdir(parents=True, exist_ok=True)
    name = re.sub(r"[^A-Za-z0-9_-]+", "_", Path(mesh_name).name.split(".")[0]).lstrip("-") or "mesh"
    table = scene.fitted["areas"]
    fit = scene.fitted["fit"]
    chosen = [r.area for r in table.itertuples() if r.kept] or \
        [r.area for r in table.itertuples() if r.verdict != "outside the mesh's bounds"]
    if not chosen:
        raise ValueError(f"{source}: no area fits these rays on {mesh_name}: nothing to write")
    lines = [f"# Areas fitted by `bvhlab specialise` to the rays of {source}.",
             f"# Run: bvhlab run {out / 'specialised.toml'} --out DIR",
             *(f"# {'kept' if r.kept else 'dropped'}: area {r.area} ({r.kind}, {r.share:.1%} of the rays): {r.reading}"
               for r in table.itertuples()),
             *(["# No area pays: the cases below are the candidates, for study."] if not any(table.kept) else []),
             "", "[experiment]", 'name = "specialised"', "per_ray = true", "",
             f"[meshes.{name}]", f"path = {_toml_value(os.path.relpath(mesh_path.resolve(), out.resolve()))}", ""]
    for k in chosen:
        lines += [f"[areas.area{k}]"] + [f"{key} = {_toml_value(v)}" for key, v in fit.areas[k].spec().items()] + [""]
    lines += ["[builds.pah]", 'local = { heuristic = "pah", orientation = "all" }', "",
              "[builds.sah]", 'local = { heuristic = "sah", orientation = "all" }', ""]
    for k in chosen:
        np.save(out / f"rays-area{k}.npy", rays[fit.assignment == k])
        lines += ["[[cases]]", f'name = "area{k}"', f'scene = "{name}"', f'area = "area{k}"',
                  f'rays = {{ file = "rays-area{k}.npy" }}', ""]
    path = out / "specialised.toml"
    path.write_text("\n".join(lines))
    return path


@app.command()
def specialise(mesh: Path = typer.Argument(..., help="mesh file"),
               rays: Path = typer.Argument(..., help="rays: (n, 8) .npy or .parquet (see `trace`)"),
               out: Path = typer.Option(..., "--out", help="directory for specialised.toml and the areas' rays"),
               max_areas: int = typer.Option(8, "--max-areas", min=1, help="areas to fit at most"),
               affinity_deg: float = typer.Option(5.0, "--affinity-deg", help="affinity of a ray to an area"),
               min_share: float = typer.Option(0.01, "--min-share", help="smallest share of the rays an area covers"),
               sample: int = typer.Option(100_000, min=100, help="rays the areas are fitted and judged on"),
               query: str = typer.Option("closest", help="closest, any (shadow rays) or all"),
               seed: int = typer.Option(0, help="seed of the sample"),
               threads: int = typer.Option(None, help="threads (default: all cores)")) -> None:
    """Fit influence areas to RAYS, keep those that pay on MESH, and write them as an experiment."""
    from .scene import Scene

    try:
        batch = R.load_rays(rays)
        with _progress() as progress:
            m = _load(mesh, progress)
            task = progress.add_task(f"fitting areas to {len(batch):,} rays", total=None)
            scene = Scene.from_rays(m, batch, max_areas=max_areas, affinity_deg=affinity_deg, min_share=min_share,
                                    sample=sample, seed=seed, query=query, threads=threads)
            progress.remove_task(task)
        written = write_specialised(out, mesh, m.name, scene, batch, str(rays))
    except (OSError, ValueError, TypeError) as e:
        _fail(str(e))
    table = Table("area", "kind", "share", "h", "h*", "measured", "kept")
    for r in scene.fitted["areas"].itertuples():
        table.add_row(str(r.area), r.kind, f"{r.share:.1%}", f"{r.h:.2f}", f"{r.h_star:.2f}", f"{r.speedup:.2f}x",
                      "yes" if r.kept else "no")
    console.print(table)
    console.print(escape(f"{len(scene.areas)} of {len(scene.fitted['areas'])} areas kept; expected speed-up "
                         f"{scene.fitted['expected_speedup']:.2f}x over the global BVH -> {written}"), soft_wrap=True)


@app.command()
def demo(scene: str = typer.Option("bunny", help="bundled scene (suzanne, bunny, sponza, upstream/<File>) or a path"),
         out: Path = typer.Option(Path("out/demo.png"), help="where to write the picture"),
         width: int = typer.Option(800, min=1), height: int = typer.Option(600, min=1),
         shading: str = typer.Option("normal", help="normal or depth"),
         threads: int = typer.Option(None, help="threads (default: all cores)")) -> None:
    """The main job on a bundled scene: build, trace a camera's rays, summarise, write a PNG."""
    try:
        path = Path(scene) if Path(scene).exists() else scene_path(scene)
        with _progress() as progress:
            mesh, bvh = _load_and_build(path, threads, progress)
            rays = R.camera_for(mesh.bounds, (width, height))
            start = time.perf_counter()
            hits = _trace(bvh, rays, "closest", False, threads, progress)
            seconds = time.perf_counter() - start
            counted = bvh.intersect(rays, stats=True, threads=threads)
        image = shade(mesh, rays, hits, (width, height), by=shading)
        written = write_png(image, out)
    except (OSError, ValueError, TypeError) as e:
        _fail(str(e))
    console.print(_summary(mesh, bvh))
    console.print(f"[bold]camera[/]          {width}x{height} = {len(rays):,} rays, {hits.hit.mean() * 100:.1f}% hit, "
                  f"{len(rays) / seconds / 1e6:.2f} Mrays/s (closest hit)")
    console.print(f"[bold]cost per ray[/]    {counted.cost.mean():.2f} (mean box tests {counted.box_tests.mean():.1f}, "
                  f"triangle tests {counted.triangle_tests.mean():.1f})")
    console.print(f"[bold]picture[/]         {escape(str(written))}", soft_wrap=True)


@app.command()
def run(file: Path = typer.Argument(..., help="experiment file (TOML; see docs/experiments.md)"),
        out: Path = typer.Option(..., "--out", help="directory for results.csv, report.md, plots, Parquet files"),
        set_: list[str] = typer.Option(None, "--set", help="override a key: --set cases.rays.count=100000"),
        dask: str = typer.Option(None, "--dask", help="run the cases on the Dask scheduler at this address"),
        plots: bool = typer.Option(True, "--plots/--no-plots", help="write the PNG plots"),
        viewer: bool = typer.Option(True, "--viewer/--no-viewer", help="write the web viewer's data (bvhlab view)"),
        threads: int = typer.Option(None, help="threads per case (default: all cores)"),
        force: bool = typer.Option(False, "--force", help="replace an --out directory that holds other files")) -> None:
    """Run an experiment: build, trace and measure every case, and write the results."""
    from .experiment import Experiment
    from .rundir import check_output_directory

    try:
        check_output_directory(out, force)  # before any case runs
        experiment = Experiment.from_toml(file, set_ or [])
        result = experiment.run(progress=not Quiet.enabled, threads=threads, dask=dask, viewer=viewer)
        written = result.write(out, plots=plots, viewer=viewer, force=force)
    except KeyboardInterrupt:
        console.print(escape(f"interrupted: nothing was written; {out} is as it was"), soft_wrap=True)
        raise typer.Exit(130) from None
    except (OSError, ValueError, TypeError) as e:
        _fail(str(e))
    if not Quiet.enabled:
        console.print(f"{len(result.results)} rows in {result.seconds:.1f} s", soft_wrap=True)
    console.print(escape(f"wrote {len(written)} files to {out} (report: {out / 'report.md'})"), soft_wrap=True)


@app.command()
def reproduce(file: Path = typer.Argument(Path("experiments/paper.toml"), help="the paper's suite"),
              out: Path = typer.Option(..., "--out", help="directory for reproduction.md, comparison.csv and each "
                                                          "configuration's results CSV"),
              study: bool = typer.Option(False, "--study/--no-study",
                                         help="also run the exact model and paper mode with each switch off"),
              scenes: str = typer.Option("held", help="'held' (the original's own scenes) or 'all'"),
              rays: int = typer.Option(None, min=1, help="rays a case (default: the file's)"),
              results: Path = typer.Option(None, "--results",
                                           help="compare this results.csv (a paper-mode run) instead of running"),
              threads: int = typer.Option(None, help="threads per case (default: all cores)")) -> None:
    """Rerun the paper's suite in paper mode and compare it with the published tables (and plot)."""
    import pandas as pd

    from .experiment import Experiment
    from .paper import SWITCHES
    from .reproduction import HELD, compare, plot_comparison, study_markdown, summary, switch_overrides

    if scenes not in ("held", "all"):
        _fail(f"--scenes must be 'held' or 'all', got {scenes!r}")
    configurations = {"paper": None}
    if study:
        configurations |= {"exact": "exact"} | {name: name for name in SWITCHES}
    runs = {}
    try:
        out.mkdir(parents=True, exist_ok=True)
        if results is not None:
            runs["paper"] = pd.read_csv(results)
            configurations = {}
        for label, off in configurations.items():
            sets = [] if off == "exact" else switch_overrides(off)
            if rays is not None:
                sets.append(f"cases.rays.count={rays}")
            experiment = Experiment.from_toml(file, sets)
            if scenes == "held":
                experiment = experiment.restricted(HELD)
            if not Quiet.enabled:
                console.print(escape(f"{label}: {len(experiment.cases)} cases"), soft_wrap=True)
            r = experiment.run(progress=not Quiet.enabled, threads=threads, viewer=False).results
            r.to_csv(out / f"{label}.csv", index=False)
            runs[label] = r
    except KeyboardInterrupt:
        raise typer.Exit(130) from None
    except (OSError, ValueError, TypeError) as e:
        _fail(str(e))
    matched = compare(runs["paper"])
    matched.to_csv(out / "comparison.csv", index=False)
    count = int(rays or runs["paper"]["rays"].iloc[0]) if len(runs["paper"]) else 0
    (out / "reproduction.md").write_text(study_markdown(runs, count))
    plot_comparison(matched, out / "reproduction.png")
    for column in ("real_cost_without_fallback", "estimated_pah_cost"):
        console.print(f"[bold]{column}[/] (ours / published, held scenes)")
        console.print(escape(summary(matched, column).to_string(index=False, float_format="%.3f")), soft_wrap=True)
    console.print(escape(f"wrote {out / 'reproduction.md'}, {out / 'reproduction.png'} and {out / 'comparison.csv'}"),
                  soft_wrap=True)


@app.command()
def view(run_dir: Path = typer.Argument(..., help="a run directory written by `bvhlab run`"),
         case: str = typer.Option(None, "--case", help="case to open first: NAME or NAME/BUILD"),
         port: int = typer.Option(8000, "--port", min=0, max=65535, help="port (0: any free one)"),
         browser: bool = typer.Option(True, "--browser/--no-browser", help="open the page in a web browser")) -> None:
    """Serve the web viewer for RUN_DIR on localhost: mesh, volumes, index cells, BVH levels, rays."""
    import webbrowser

    from .viewer import ViewerError, case_query, load_manifest, make_server

    try:
        query = case_query(load_manifest(run_dir), case)
        server = make_server(run_dir, port)
    except ViewerError as e:
        _fail(str(e))
    url = f"http://127.0.0.1:{server.server_address[1]}/{query}"
    console.print(escape(f"serving {run_dir} at {url} (Ctrl-C stops)"), soft_wrap=True)
    console.file.flush()
    if browser:
        webbrowser.open(url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()


@app.callback()
def main(quiet: bool = typer.Option(False, "--quiet", help="no progress bars")) -> None:
    Quiet.enabled = quiet


if __name__ == "__main__":
    app()
