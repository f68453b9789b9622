"""bvhlab against Embree 3 (Debian's libembree-dev): build time and single-ray closest-hit
throughput on the same meshes and the same rays, with one thread and with all threads, for
bvhlab's binary tree and its 4- and 8-wide trees; and bvhlab's PAH builds against its SAH
builds of the same triangles.

    python bench/vs_embree.py [MESH ...] [--rays 262144] [--repeats 5] [--widths 2 4 8]

With no meshes it uses the bundled Suzanne, Stanford bunny and Crytek Sponza. The ray sets:
two orthographic grids and a perspective camera that frame each mesh's silhouette (coherent;
most rays hit), and rays from uniform points of the bounds in uniform directions (random).
The trace table (`trace`) prints medians (each run times bvhlab and Embree in turns) and the
bvhlab/Embree ratios per width (build: lower is better, Embree's medium-quality
rtcCommitScene; Mrays/s: higher is better, bvhlab's batch call on the rays as given, every ray
checked and neighbours of one direction close together traced as packets, against Embree's
rtcIntersect1 ray by ray), then the widest tree's batch
call in its coherent order (its Morton sort included; packets of rays of one direction) against
Embree's coherent stream (rtcIntersect1M) on the rays as given, the share of rays that hit, and
how many rays bvhlab answers wrongly (rays whose hits differ from Embree's are settled by brute
force over every triangle; the coherent batch must answer as the same tree ray by ray, to the
bit).

The quality table (`quality`) puts bvhlab's quality="high" build (spatial splits, reinsertion)
against Embree's high-quality build (spatial splits; RTC_BUILD_QUALITY_HIGH), one thread, on the
perspective camera's rays and the random rays, beside both medium builds: build times, Mrays/s
and the traced trees' SAH costs.

The core table (`isa`) times each compiled core of the installed Python package (one an
instruction set: bvhlab.isa, docs/isa.md), each in its own process with BVHLAB_ISA, one thread, at
its default width: Python's Bvh.intersect on the trace table's rays against Embree's
rtcIntersect1, and the build.

The scene table (`scene`) traces each area's own rays through a specialised Scene (one local
PAH BVH for the area, the global SAH BVH for what is left) with segments cut to the volume and
extended to infinity: Scene.trace gets the rays in the order they were sampled (its coherent
ordering is part of the time), Embree the better of that order and a Morton order for
rtcIntersect1 and the Morton order for its coherent stream (rtcIntersect1M, coherent flag,
256 rays a call; timed in the C++ harness, without Python's overhead). Also the global BVH
alone, the share resolved locally, whether the scene kept a ray-space tree or grid for the area
(Scene.ray_space_trees, docs/coherent.md) and, where it did, the same scene without one
(ray_space="off"), and the answers that differ from the global BVH's, with and without
counters (must be 0).

The workload table (`workloads`) runs the two workloads of bvhlab.workloads (shadow rays
toward two lights over the bunny, any hit; a heliostat field's sun rays, closest hit, and its
blocking rays traced from the receiver, any hit): the global BVH alone (its faster order), the scene of
every area fit_areas finds, Scene.from_rays (the areas whose break-even pays), and Embree
(rtcIntersect1 for closest hits, rtcOccluded1 for any hits, on a Morton order of the rays).

The PAH table (`pah`) times PAH + SPFH builds against SAH builds over the same triangles (those
that meet a plane and a point area framing each mesh), and gives both trees' predicted cost under
the area (the expected all-hits cost of its rays).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

import bvhlab
from bvhlab import rays as R

ROOT = Path(__file__).resolve().parent.parent
BUILD = ROOT / "build" / "bench"
EXE = BUILD / "bench" / "bvhlab_vs_embree"


def build_executable() -> None:
    subprocess.run(["cmake", "-S", str(ROOT), "-B", str(BUILD), "-G", "Ninja", "-DBVHLAB_BUILD_BENCH=ON",
                    "-DBVHLAB_BUILD_TESTS=OFF", "-DCMAKE_BUILD_TYPE=Release"], check=True, stdout=subprocess.DEVNULL)
    subprocess.run(["cmake", "--build", str(BUILD), "--target", "bvhlab_vs_embree"], check=True,
                   stdout=subprocess.DEVNULL)


def ray_sets(mesh: bvhlab.Mesh, count: int) -> dict[str, np.ndarray]:
    side = int(round(np.sqrt(count)))
    points = mesh.vertices[np.unique(mesh.faces)]
    return {
        "ortho axis": R.framed_orthographic(points, (0.0, 0.0, -1.0), (side, side)),
        "ortho oblique": R.framed_orthographic(points, (-0.48, -0.6, -0.64), (side, side)),
        "perspective": R.framed_perspective(points, (side, side)),
        "random": R.random_in_bounds(mesh.bounds, side * side, seed=1),
    }


def run_case(mesh: bvhlab.Mesh, rays: np.ndarray, threads: int, repeats: int, width: int | None = None,
             **options) -> dict:
    """One harness run; `options` are its NAME=VALUE settings (optimize, embree_quality)."""
    with tempfile.NamedTemporaryFile(suffix=".bin", delete=False) as f:
        np.array([len(mesh.vertices), len(mesh.faces), len(rays)], dtype=np.uint64).tofile(f)
        mesh.vertices.tofile(f)
        mesh.faces.tofile(f)
        rays.tofile(f)
        path = f.name
    try:
        settings = ({"width": width} if width else {}) | options
        args = [str(EXE), path, str(threads), str(repeats)] + [f"{k}={v}" for k, v in settings.items()]
        out = subprocess.run(args, check=True, capture_output=True, text=True)
    finally:
        os.unlink(path)
    result = json.loads(out.stdout)
    result["details"] = out.stderr.strip()
    return result


def framing_areas(mesh: bvhlab.Mesh) -> dict[str, bvhlab.InfluenceArea]:
    lo, hi = mesh.bounds.astype(np.float64)
    c, r = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    d = np.array([-0.48, -0.6, -0.64])
    return {
        "plane": bvhlab.PlaneArea(c - d * r * 1.1, d, size=(2 * r, 2 * r), depth=2.2 * r),
        "point": bvhlab.PointArea(c - d * 2.5 * r, d, fov=(50, 50), near=0.5 * r, far=5 * r),
    }


def pah_table(paths: list[Path], repeats: int, console: Console) -> Table:
    table = Table(title=f"PAH + SPFH against SAH builds of the same triangles (median of {repeats})")
    for col in ("mesh", "area", "tris", "threads", "SAH ms", "PAH ms", "PAH/SAH", "SAH tree cost", "PAH tree cost"):
        table.add_column(col, justify="left" if col in ("mesh", "area") else "right")
    with console.status("PAH builds") as status:
        for path in paths:
            mesh = bvhlab.load_mesh(path)
            for name, area in framing_areas(mesh).items():
                tris = area.select_triangles(mesh)
                for threads in (1, os.cpu_count() or 1):
                    status.update(f"{path.name}: {name} area, {threads} thread(s)")
                    times = {}
                    for h in ("sah", "pah"):
                        runs = [bvhlab.build_bvh(mesh, heuristic=h, orientation="facing" if h == "pah" else "all",
                                                 area=area, triangles=tris, threads=threads) for _ in range(repeats)]
                        times[h] = (float(np.median([b.build_seconds for b in runs])), runs[0])
                    (ts, sah), (tp, pah) = times["sah"], times["pah"]
                    table.add_row(path.name, name, str(len(tris)), str(threads), f"{ts * 1e3:.1f}", f"{tp * 1e3:.1f}",
                                  f"{tp / ts:.2f}x", f"{sah.cost(area=area):.2f}", f"{pah.cost(area=area):.2f}")
    return table


def scene_cases() -> list[tuple[str, bvhlab.Mesh, str, bvhlab.InfluenceArea]]:
    """(label, mesh, case, area): framing areas for the bunny and Sponza, and some of the
    paper's cases (experiments/paper.toml; Sponza at the paper's scale)."""
    cases = []
    for name in ("bunny", "sponza"):
        mesh = bvhlab.load_mesh(bvhlab.scene_path(name))
        cases += [(name, mesh, kind, area) for kind, area in framing_areas(mesh).items()]
    sponza = bvhlab.load_mesh(bvhlab.scene_path("sponza"))
    paper_sponza = bvhlab.Mesh(sponza.vertices * 0.1, sponza.faces, name="sponza x0.1")
    cottage = bvhlab.load_mesh(bvhlab.scene_path("upstream/Cottage"))
    wood = bvhlab.load_mesh(bvhlab.scene_path("upstream/WoodScene"))
    cases += [
        ("sponza x0.1", paper_sponza, "plane parallel", bvhlab.PlaneArea((-9, 11, -1), (1, 0, 0), (32, 22), 50)),
        ("sponza x0.1", paper_sponza, "point parallel", bvhlab.PointArea((-9, 11, -1), (1, 0, 0), (70, 50), 1, 50)),
        ("Cottage", cottage, "plane parallel", bvhlab.PlaneArea((10, 2.8, 0), (-1, 0, 0), (12, 5.2), 35)),
        ("Cottage", cottage, "point oblique", bvhlab.PointArea((15, 7, -11), (-1, -0.45, 0.75), (50, 30), 1, 35)),
        ("WoodScene", wood, "plane 45", bvhlab.PlaneArea((2.5, 0.8, -3), (-1, 0, 1), (3, 2), 10)),
        ("WoodScene", wood, "point 15", bvhlab.PointArea((2.5, 0.8, -0.3), (-0.966, 0, 0.259), (90, 60), 1, 10)),
    ]
    return cases


def scene_table(count: int, repeats: int, console: Console) -> tuple[Table, int]:
    table = Table(title=f"Specialised Scene on each area's own rays ({count} rays, median of {repeats})")
    for col in ("mesh", "area", "segment", "threads", "Mrays/s scene", "Mrays/s no ray space", "Mrays/s global",
                "Mrays/s Embree", "Mrays/s stream", "scene/Embree", "scene/stream", "local %", "ray space", "verdict",
                "differ"):
        table.add_column(col, justify="left" if col in ("mesh", "area", "segment", "verdict") else "right")
    worst = 0
    with console.status("scenes") as status:
        for label, mesh, case, area in scene_cases():
            scene = bvhlab.Scene(mesh, [area])
            kept = scene.ray_space_trees[0]
            plain = bvhlab.Scene(mesh, [area], ray_space="off") if kept else scene
            glob = scene.global_bvh
            sampled = area.sample_rays(count, seed=1)
            infinite = sampled.copy()
            infinite[:, 7] = np.inf
            for segment, rays in (("volume", sampled), ("infinite", infinite)):
                verdict = scene.break_even(rays, timing=False).verdict.iloc[0]
                coherent = np.ascontiguousarray(rays[R.morton_order(rays)])
                for threads in (1, os.cpu_count() or 1):
                    status.update(f"{label}: {case}, {segment} segments, {threads} thread(s)")
                    # bvhlab gets the rays in the order they were sampled; Embree the better of that
                    # order and a Morton order for rtcIntersect1, and the Morton order for its stream.
                    ours = rate(lambda: scene.trace(rays, threads=threads), len(rays), repeats)
                    without = rate(lambda: plain.trace(rays, threads=threads), len(rays), repeats) if kept else ours
                    alone = rate(lambda: glob.intersect(rays, threads=threads), len(rays), repeats)
                    as_sampled = run_case(mesh, rays, threads, repeats)
                    in_order = run_case(mesh, coherent, threads, repeats)
                    single = len(rays) / min(as_sampled["trace_embree_s"], in_order["trace_embree_s"]) / 1e6
                    stream = len(rays) / in_order["trace_embree_stream_s"] / 1e6
                    hits, ref = scene.trace(rays, stats=True), glob.intersect(rays)
                    fast = scene.trace(rays, threads=threads)
                    differ = int(np.sum((hits.t != ref.t) | (hits.prim != ref.prim) |
                                        (fast.t != ref.t) | (fast.prim != ref.prim)))
                    worst = max(worst, differ)
                    table.add_row(label, case, segment, str(threads), f"{ours:.2f}", f"{without:.2f}", f"{alone:.2f}",
                                  f"{single:.2f}", f"{stream:.2f}", f"{ours / single:.2f}x", f"{ours / stream:.2f}x",
                                  f"{100 * hits.resolved_locally.mean():.1f}", "yes" if kept else "no", verdict,
                                  str(differ))
    return table, worst


def median_seconds(fn, repeats: int) -> float:
    """The median wall-clock time of `repeats` runs of fn()."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def rate(fn, rays: int, repeats: int) -> float:
    """Mrays/s of `rays` rays from the median of `repeats` runs of fn()."""
    return rays / median_seconds(fn, repeats) / 1e6


def workload_sets(count: int) -> list[tuple[str, bvhlab.Mesh, np.ndarray, str]]:
    """The two workloads' rays (bvhlab.workloads): shadow rays toward two lights over the bunny,
    and a heliostat field's sun rays and blocking rays (traced from the receiver)."""
    from bvhlab import workloads as W

    bunny = bvhlab.load_mesh(bvhlab.scene_path("bunny"))
    lights = W.default_lights(bunny)
    side = int(np.sqrt(count / 2 / 0.3))  # about count shadow rays: a third of the pixels hit
    _, _, shadows = W.shadow_workload(bunny, lights, (side, side))
    field, receiver, sun, mirrors = W.heliostat_field()
    sun_rays = W.sun_area(field, sun).sample_rays(count, seed=1)
    hits = bvhlab.build_bvh(field).intersect(sun_rays)
    block = W.blocking_rays(field, sun_rays, hits, receiver, mirrors)
    return [("bunny", bunny, shadows, "shadow rays"), ("heliostat", field, sun_rays, "sun rays"),
            ("heliostat", field, block, "blocking rays")]


def workload_table(count: int, repeats: int, console: Console) -> tuple[Table, int]:

    table = Table(title=f"Workloads: the global BVH, the scene fit_areas finds, Scene.from_rays, Embree "
                        f"(median of {repeats})")
    for col in ("workload", "rays", "query", "threads", "Mrays/s global", "Mrays/s fitted", "Mrays/s from_rays",
                "kept", "Mrays/s Embree", "fitted/global", "fitted/Embree", "differ"):
        table.add_column(col, justify="left" if col in ("workload", "query") else "right")
    worst = 0
    with console.status("workloads") as status:
        for mesh_name, mesh, rays, label in workload_sets(count):
            query = "closest" if label == "sun rays" else "any"
            fitted = bvhlab.fit_areas(rays, bounds=mesh.bounds)
            scene = bvhlab.Scene(mesh, fitted.areas)
            paying = bvhlab.Scene.from_rays(mesh, rays, query=query)
            glob = scene.global_bvh
            reference = glob.intersect(rays, query)
            for threads in (1, os.cpu_count() or 1):
                status.update(f"{mesh_name}: {label}, {threads} thread(s)")


                alone = max(rate(lambda o=o: glob.intersect(rays, query, threads=threads, order=o), len(rays), repeats)
                            for o in bvhlab.bvh.ORDERS)
                ours = rate(lambda: scene.trace(rays, query, threads=threads), len(rays), repeats)
                kept = rate(lambda: paying.trace(rays, query, threads=threads), len(rays), repeats)
                coherent = np.ascontiguousarray(rays[R.morton_order(rays)])
                embree = run_case(mesh, coherent, threads, repeats)
                key = "trace_embree_s" if query == "closest" else "trace_embree_occluded_s"
                theirs = len(rays) / embree[key] / 1e6
                got = scene.trace(rays, query, threads=threads)
                differ = int(np.sum(got.hit != reference.hit) + (np.sum(got.t != reference.t) if query == "closest"
                                                                   else 0))
                worst = max(worst, differ)
                table.add_row(f"{mesh_name}: {label}", f"{len(rays):,}", query, str(threads), f"{alone:.2f}",
                              f"{ours:.2f}", f"{kept:.2f}", f"{len(paying.areas)}/{len(fitted)}", f"{theirs:.2f}",
                              f"{ours / alone:.2f}x", f"{ours / theirs:.2f}x", str(differ))
    return table, worst


def trace_table(paths: list[Path], args, console: Console) -> int:
    """The first table; returns the most wrong answers of any run."""
    widths = args.widths
    table = Table(title=f"bvhlab vs Embree 3 ({args.rays} rays per set, median of {args.repeats})")
    for col in ("mesh", "tris", "rays", "threads", "build ms Embree", *[f"build w{w}" for w in widths],
                "Mrays/s Embree", *[f"Mrays/s w{w}" for w in widths], *[f"ratio w{w}" for w in widths],
                "Mrays/s stream", f"Mrays/s w{widths[-1]} coherent", "coherent/stream", "hit %", "wrong"):
        table.add_column(col, justify="right" if col not in ("mesh", "rays") else "left")
    worst = 0
    notes = []
    with console.status("running") as status:
        for path in paths:
            mesh = bvhlab.load_mesh(path)
            for name, rays in ray_sets(mesh, args.rays).items():
                for threads in (1, os.cpu_count() or 1):
                    runs = {}
                    for w in widths:
                        status.update(f"{path.name}: {name}, {threads} thread(s), width {w}")
                        runs[w] = run_case(mesh, rays, threads, args.repeats, w)
                        worst = max(worst, runs[w]["wrong"], runs[w]["coherent_differ"])
                        if runs[w]["details"] and threads == 1:
                            notes += [f"{path.name}, {name}, width {w}: {line}"
                                      for line in runs[w]["details"].splitlines()]
                    last = runs[widths[-1]]
                    embree = last["rays"] / last["trace_embree_s"] / 1e6
                    table.add_row(
                        path.name, str(mesh.triangle_count), name, str(threads),
                        f"{last['build_embree_s'] * 1e3:.1f}",
                        *[f"{r['build_bvhlab_s'] / r['build_embree_s']:.2f}x" for r in runs.values()],
                        f"{embree:.2f}",
                        *[f"{r['rays'] / r['trace_bvhlab_s'] / 1e6:.2f}" for r in runs.values()],
                        *[f"{r['trace_embree_s'] / r['trace_bvhlab_s']:.2f}x" for r in runs.values()],
                        f"{last['rays'] / last['trace_embree_stream_s'] / 1e6:.2f}",
                        f"{last['rays'] / last['trace_bvhlab_coherent_s'] / 1e6:.2f}",
                        f"{last['trace_embree_stream_s'] / last['trace_bvhlab_coherent_s']:.2f}x",
                        f"{100 * last['hits'] / last['rays']:.1f}",
                        str(max(max(r["wrong"], r["coherent_differ"]) for r in runs.values())),
                    )
    console.print(table)
    for line in notes:
        console.print(line, soft_wrap=True)
    console.print("build wN: bvhlab time / Embree time at width N (lower is better); ratio wN: bvhlab Mrays/s at "
                  "width N / Embree's, each pair timed in turns in one run (higher is better). stream: Embree's "
                  "rtcIntersect1M (coherent flag) on the rays as given; coherent: bvhlab's batch call with "
                  "order=\"coherent\" (its Morton sort included; packets of rays of one direction), its answers "
                  "checked against the same tree ray by ray (counted in wrong).")
    return worst


# Run by each compiled core in its own process: build and batch-call times on the ray sets.
CORE_TIMES = r"""
import json, sys
import bvhlab
sys.path.insert(0, sys.argv[1])
from vs_embree import median_seconds, ray_sets
mesh, count, repeats = bvhlab.load_mesh(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
median = lambda fn: median_seconds(fn, repeats)
bvh = bvhlab.build_bvh(mesh, threads=1)
out = {"isa": bvhlab.ISA, "width": bvh.width, "build_s": median(lambda: bvhlab.build_bvh(mesh, threads=1))}
for name, rays in ray_sets(mesh, count).items():
    out[name] = median(lambda: bvh.intersect(rays, threads=1))
print(json.dumps(out))
"""


def isa_table(paths: list[Path], args, console: Console) -> Table:
    """Each compiled core of the installed package (bvhlab.isa), one thread, its default width:
    the Python batch call against Embree's rtcIntersect1 on the same rays."""
    cores = bvhlab.isa.available()
    table = Table(title=f"The package's compiled cores, one thread ({args.rays} rays per set, median of "
                        f"{args.repeats}); Python's Bvh.intersect against Embree")
    for col in ("mesh", "rays", "Mrays/s Embree", *[f"{c} (w)" for c in cores], *[f"{c}/Embree" for c in cores]):
        table.add_column(col, justify="left" if col in ("mesh", "rays") else "right")
    with console.status("compiled cores") as status:
        for path in paths:
            mesh = bvhlab.load_mesh(path)
            times = {}
            for core in cores:
                status.update(f"{path.name}: the {core} core")
                done = subprocess.run([sys.executable, "-c", CORE_TIMES, str(Path(__file__).parent), str(path),
                                       str(args.rays), str(args.repeats)], env=dict(os.environ, BVHLAB_ISA=core),
                                      check=True, capture_output=True, text=True)
                times[core] = json.loads(done.stdout)
            for name, rays in ray_sets(mesh, args.rays).items():
                status.update(f"{path.name}: {name}, Embree")
                embree = len(rays) / run_case(mesh, rays, 1, args.repeats)["trace_embree_s"] / 1e6
                ours = {c: len(rays) / t[name] / 1e6 for c, t in times.items()}
                table.add_row(path.name, name, f"{embree:.2f}",
                              *[f"{ours[c]:.2f} ({times[c]['width']})" for c in cores],
                              *[f"{ours[c] / embree:.2f}x" for c in cores])
            table.add_row(path.name, "build ms", "", *[f"{times[c]['build_s'] * 1e3:.1f}" for c in cores],
                          *["" for _ in cores])
    return table


def quality_table(paths: list[Path], args, console: Console) -> int:
    """bvhlab's quality="high" build (spatial splits, reinsertion) against Embree's high-quality
    build (spatial splits), and both against their medium builds, one thread, on a camera's
    rays (coherent) and random rays: build times, Mrays/s, the ratios and the traced trees'
    SAH costs."""
    width = args.widths[-1]
    table = Table(title=f"bvhlab quality high against Embree's high-quality build, width {width}, one thread "
                        f"(median of {args.repeats})")
    for col in ("mesh", "tris", "rays", "build ms", "build ms high", "Embree ms", "Embree high ms", "build high/high",
                "Mrays/s", "Mrays/s high", "Embree", "Embree high", "high/high", "high/Embree", "SAH", "SAH high",
                "wrong"):
        table.add_column(col, justify="right" if col not in ("mesh", "rays") else "left")
    worst = 0
    with console.status("running") as status:
        for path in paths:
            mesh = bvhlab.load_mesh(path)
            sets = ray_sets(mesh, args.rays)
            for name in ("perspective", "random"):
                status.update(f"{path.name}: {name}")
                runs = [run_case(mesh, sets[name], 1, args.repeats, width, quality=q, embree_quality=q)
                        for q in ("medium", "high")]
                medium, high = runs
                worst = max(worst, medium["wrong"], high["wrong"])
                mrays = [r["rays"] / r[k] / 1e6 for r, k in ((medium, "trace_bvhlab_s"), (high, "trace_bvhlab_s"),
                                                               (medium, "trace_embree_s"), (high, "trace_embree_s"))]
                table.add_row(
                    path.name, str(mesh.triangle_count), name,
                    *[f"{r[k] * 1e3:.1f}" for r, k in ((medium, "build_bvhlab_s"), (high, "build_bvhlab_s"),
                                                        (medium, "build_embree_s"), (high, "build_embree_s"))],
                    f"{high['build_bvhlab_s'] / high['build_embree_s']:.2f}x",
                    *[f"{m:.2f}" for m in mrays], f"{mrays[1] / mrays[3]:.2f}x", f"{mrays[1] / mrays[2]:.2f}x",
                    f"{medium['sah_cost']:.2f}", f"{high['sah_cost']:.2f}", str(worst))
    console.print(table)
    console.print("high: bvhlab quality='high' (spatial splits, 3 rounds of reinsertion) and Embree's "
                  "RTC_BUILD_QUALITY_HIGH; high/high: their Mrays/s; high/Embree: bvhlab's high against Embree's "
                  "medium build. SAH: the traced tree's cost (bvhlab's medium and high builds).")
    return worst


TABLES = ("trace", "quality", "isa", "pah", "scene", "workloads")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("meshes", nargs="*", help="mesh files (default: bundled suzanne, bunny, sponza)")
    parser.add_argument("--rays", type=int, default=262144, help="rays per set (a square grid)")
    parser.add_argument("--repeats", type=int, default=5, help="runs per measurement (the median is shown)")
    parser.add_argument("--widths", type=int, nargs="+", default=[2, 4, 8], choices=[2, 4, 8],
                        help="tree widths to time (default: 2 4 8)")
    parser.add_argument("--skip", nargs="*", default=[], choices=TABLES, help="tables to leave out")
    parser.add_argument("--only", nargs="*", default=[], choices=TABLES, help="the tables to print (default: all)")
    args = parser.parse_args()
    if args.only:
        args.skip = [t for t in TABLES if t not in args.only]
    paths = [Path(p) for p in args.meshes] or [bvhlab.scene_path(n) for n in ("suzanne", "bunny", "sponza")]
    console = Console(width=200)
    with console.status("building the benchmark executable (an incremental build: it follows the sources)"):
        build_executable()
    worst = trace_table(paths, args, console) if "trace" not in args.skip else 0
    if "quality" not in args.skip:
        worst = max(worst, quality_table(paths, args, console))
    if "isa" not in args.skip:
        console.print(isa_table(paths, args, console))
    differ = 0
    if "pah" not in args.skip:
        console.print(pah_table(paths, args.repeats, console))
    if "scene" not in args.skip:
        table, differ = scene_table(args.rays, args.repeats, console)
        console.print(table)
    wrong = 0
    if "workloads" not in args.skip:
        table, wrong = workload_table(args.rays, args.repeats, console)
        console.print(table)
    return 1 if worst or differ or wrong else 0


if __name__ == "__main__":
    sys.exit(main())
